"""Files that anyone could have written: where the package's files are
(:mod:`.resources`), the strategy and part JSON Schema (:mod:`.schema`) and JSON
values read with errors that name their path (:mod:`.jsonpath`)."""
