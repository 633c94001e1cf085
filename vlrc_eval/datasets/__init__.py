"""Dataset layouts (docs/design.md section 8 "Datasets"): one module per layout behind the
interface of :mod:`.base`; nothing outside this package knows a dataset's file names."""

# the RGB-D scene layouts (name -> module): the conformance registry (docs/conformance.md)
INDOOR_LAYOUTS = {"scannet": "vlrc_eval.datasets.scannet", "replica": "vlrc_eval.datasets.replica"}
