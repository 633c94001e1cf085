"""Protocol presets (TOML), installed as vlrc_eval.presets."""
