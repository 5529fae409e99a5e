"""Name -> definition tables found by reading a package, so adding an entry is adding a file.

The task registry (`tasks.registry.TASKS`) and the cost registry
(`costs.registry.COST_MODELS`) are catalogues: a task is a module of `tasks/` that
assigns `TASK` at module level, a cost model a module of `costs/` that assigns
`COST_MODEL`. On first use a catalogue reads the source of each module directly in its
package, imports only the modules that assign its attribute, and checks that each
definition is a class of the right kind named after its module, so a name says which
file to open. Reading before importing matters: importing every module of `tasks/`
would import Gymnasium and register its environments just to list the tasks.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
from collections.abc import Callable, Iterator, Mapping
from functools import cached_property
from pathlib import Path
from typing import Any, TypeVar

Entry = TypeVar("Entry", bound=type)


class UnknownName(KeyError):
    """A name no module of the catalogue's package defines; the message lists the known ones."""

    def __str__(self) -> str:
        return str(self.args[0])


def modules_defining(package: str, attribute: str) -> list[str]:
    """The modules directly in `package` (not its subpackages) that assign `attribute` at
    module level, by name; read from their source, none imported."""
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        raise ValueError(f"{package!r} is not a package")
    found = []
    for location in spec.submodule_search_locations:
        for path in sorted(Path(location).glob("*.py")):
            if path.stem != "__init__" and _assigns(ast.parse(path.read_text(), str(path)), attribute):
                found.append(path.stem)
    return sorted(found)


def _assigns(module: ast.Module, attribute: str) -> bool:
    for statement in module.body:
        targets = statement.targets if isinstance(statement, ast.Assign) else []
        if isinstance(statement, ast.AnnAssign):
            targets = [statement.target]
        if any(isinstance(target, ast.Name) and target.id == attribute for target in targets):
            return True
    return False


class Catalogue(Mapping[str, Entry]):
    """Name -> the class that the module of that name in `package` assigns to `attribute`.

    `kind` is the base class every entry must subclass, `name_of` reads the name an entry
    declares (it must be its module's name), `what` names an entry in errors ("task"),
    and `order` sorts the entries (by name unless given), so listings never depend on
    the file system.
    """

    def __init__(
        self,
        package: str,
        attribute: str,
        kind: type,
        name_of: Callable[[Any], str],
        what: str,
        order: Callable[[Any], Any] | None = None,
    ) -> None:
        self.package, self.attribute, self.kind, self.name_of, self.what = package, attribute, kind, name_of, what
        self.order = order or name_of

    @cached_property
    def _entries(self) -> dict[str, Entry]:
        entries = []
        for module_name in modules_defining(self.package, self.attribute):
            where = f"{self.package}/{module_name}.py"
            entry = getattr(importlib.import_module(f"{self.package}.{module_name}"), self.attribute)
            if not (isinstance(entry, type) and issubclass(entry, self.kind)):
                raise TypeError(f"{where}: {self.attribute}={entry!r} must be a {self.kind.__name__} subclass")
            if self.name_of(entry) != module_name:
                raise ValueError(
                    f"{where}: {self.attribute} is named {self.name_of(entry)!r}; "
                    f"a {self.what} is named after its module, {module_name!r}"
                )
            entries.append(entry)
        return {self.name_of(entry): entry for entry in sorted(entries, key=self.order)}

    def __getitem__(self, name: str) -> Entry:
        try:
            return self._entries[name]
        except KeyError:
            raise UnknownName(
                f"no {self.what} {name!r}; known: {', '.join(self._entries)} "
                f"(the modules of {self.package}/ that define {self.attribute})"
            ) from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"Catalogue({self.package}.*.{self.attribute}: {', '.join(self._entries)})"
