"""Dataset layouts (docs/design.md section 8 "Datasets"): one module per layout behind the
interface of :mod:`.base`; nothing outside this package knows a dataset's file names."""
