"""The plumbing every command shares (docs/design.md section 8): one name per meaning for
the options (``options``), command -> Job (``registry``), presets (``presets``, and the
3D benchmarks' tables in ``bench3d``), frame ranges and pairing (``frame_range``,
``pairing``), progress, provenance of inputs (``provenance``), cache folders
(``cache_dir``), the checks and sums of shard merges (``merging``) and the picture queue
(``pictures``). Nothing here is a command."""
