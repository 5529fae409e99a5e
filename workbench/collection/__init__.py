"""Tiled expert collection into a dataset folder, and the dataset's exports
(npz, HDF5, Minari, Rerun). The on-disk format itself is `rl.dataset`."""
