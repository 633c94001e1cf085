"""docs/cluster.md's recipes, run as written on the synthetic street: the SLURM array script
(each task with its SLURM_ARRAY_TASK_ID) and the xargs recipe, both through ``xargs -P 2``,
then the merge; the merged result equals a single run byte for byte (the CSV table, and the
JSON's metrics, per-sequence numbers, per-frame rows where the command has them, and
state); only the timings and the shard label differ."""
from __future__ import annotations

import json
import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "cluster.md"
SHARDS = 3


def recipe(name: str) -> str:
    """The bash block after ``<!-- cluster-recipe: NAME -->`` in docs/cluster.md."""
    text = DOC.read_text()
    match = re.search(r"<!-- cluster-recipe: " + re.escape(name) + r" -->\s*```bash\n(.*?)```",
                      text, re.S)
    assert match, f"docs/cluster.md has no cluster-recipe block {name!r}"
    return match.group(1)


def test_recipes_are_there_and_use_one_command():
    shard = recipe("slurm-shard")
    xargs = recipe("xargs")
    assert "--shard \"$I/$N\"" in shard and "SLURM_ARRAY_TASK_ID" in shard
    assert "xargs -P \"$JOBS\"" in xargs and "--shard {}/\"$N\"" in xargs
    assert "vlrc-eval merge" in recipe("slurm-merge") and "vlrc-eval merge" in xargs
    # the task's evaluation command is the same in both recipes (options and their order)
    def options(block):
        cmd = block[block.index("vlrc-eval kitti-seg"):].replace("\\\n", " ")
        return re.findall(r"(--?[a-z-]+)", cmd.split("\n")[0])
    assert options(shard) == options(xargs)


@pytest.fixture(scope="module")
def street(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("cluster")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    # the recipes call `vlrc-eval`: a shim on PATH runs this checkout's toolkit
    bin_dir = root / "bin"
    bin_dir.mkdir()
    shim = bin_dir / "vlrc-eval"
    shim.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m vlrc_eval "$@"\n')
    shim.chmod(shim.stat().st_mode | stat.S_IEXEC)
    env["PATH"] = f"{bin_dir}{os.pathsep}{env.get('PATH', '')}"
    kitti = root / "street"
    subprocess.run(["vlrc-eval", "synth", str(kitti), "--n-frames", "8", "--width", "320",
                    "--height", "96", "--lidar-azimuth", "256", "-q"], env=env, check=True,
                   capture_output=True)
    env.update(KITTI=str(kitti), PRED=str(kitti / "gt"),
               MODEL=str(kitti / "models" / "synth_clip.onnx"),
               TEXT=str(kitti / "models" / "synth_clip_text.npz"),
               LABELS=str(kitti / "labels"), CACHE=str(root / "shared-cache"),
               N=str(SHARDS), JOBS="2", VLRC_EVAL_THREADS="1")
    single = root / "single"
    single.mkdir()
    table = subprocess.run(
        ["vlrc-eval", "kitti-seg", "--kitti", env["KITTI"], "--pred", env["PRED"],
         "--model", env["MODEL"], "--text-embeddings", env["TEXT"], "--labels", env["LABELS"],
         "--cache", str(root / "single-cache"), "-o", str(single / "result.json"), "-q",
         "--format", "csv"], env=env, check=True, capture_output=True, text=True).stdout
    (single / "table.csv").write_text(table)
    return {"root": root, "env": env, "single": single}


def same_as_single(out: Path, single: Path) -> None:
    assert (out / "merged.csv").read_bytes() == (single / "table.csv").read_bytes()
    merged = json.loads((out / "merged.json").read_text())
    one = json.loads((single / "result.json").read_text())
    assert set(merged) == set(one)
    for key in ("metrics", "per_sequence", "per_frame", "state"):
        assert json.dumps(merged.get(key), sort_keys=True) == \
            json.dumps(one.get(key), sort_keys=True), key
    assert merged["config"]["shard"] == "merged"
    assert {k: v for k, v in merged["config"].items() if k != "shard"} == \
        {k: v for k, v in one["config"].items() if k != "shard"}
    assert merged["metrics"]["n_frames"] == 8


def test_xargs_recipe_merges_to_the_single_run(street, tmp_path):
    env = dict(street["env"], OUT=str(tmp_path))
    subprocess.run(["bash", "-c", recipe("xargs")], env=env, check=True, capture_output=True)
    assert sorted(p.name for p in tmp_path.glob("shard-*.json")) == \
        [f"shard-{i}.json" for i in range(SHARDS)]
    same_as_single(tmp_path, street["single"])


def test_slurm_array_scripts_merge_to_the_single_run(street, tmp_path):
    """Each array task is the sbatch script run with its SLURM_ARRAY_TASK_ID (the #SBATCH
    lines are comments to bash), two at a time; then the merge job's script."""
    env = dict(street["env"], OUT=str(tmp_path))
    (tmp_path / "shard.sbatch").write_text(recipe("slurm-shard"))
    (tmp_path / "merge.sbatch").write_text(recipe("slurm-merge"))
    tasks = (f"seq 0 $((N - 1)) | xargs -P 2 -I{{}} env SLURM_ARRAY_TASK_ID={{}} "
             f"bash {tmp_path / 'shard.sbatch'}")
    subprocess.run(["bash", "-c", tasks], env=env, check=True, capture_output=True)
    subprocess.run(["bash", str(tmp_path / "merge.sbatch")], env=env, check=True,
                   capture_output=True)
    same_as_single(tmp_path, street["single"])
