"""``vlrc-eval export``: the paper's models as ONNX files the toolkit reads (docs/models.md).

The only package that imports torch and transformers (the ``export`` extra: ``pip install -e
".[export]"`` in a clone), lazily, inside functions. One module per exporter (``clipseg``,
``segformer``, ``maskclip``, ``clip_text``); ``common`` loads checkpoints (local folders
first, ``HF_HUB_OFFLINE`` respected), writes one self-contained ``.onnx`` atomically with its
sidecar, checks parity against torch and opens the file with the toolkit's own loader.
"""
