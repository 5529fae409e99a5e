"""A preset end to end: budgets, teacher evaluation, collection, training, export and
report, and the background jobs the page starts for each step."""
