"""Every picture and page the toolkit draws (docs/pictures.md, docs/report.md), beside ``io/``:
they read arrays and results, never a dataset's files, and write PNG / HTML through
``io/atomic``. matplotlib (and jinja2 for the report page) are imported inside functions.
"""
