"""One Job per run, whoever asks: the CLI and the Python API build it with the protocol's
``job_from_options`` and hand it to ``run(Job) -> Result``.

For every command with a Job, the command line with only its required arguments and the API
with the same values build equal Jobs (so the API's defaults are the CLI's), and every protocol
module has both halves.
"""
import importlib
import inspect

import pytest

from vlrc_eval.cli.main import main
from vlrc_eval.errors import ConfigError
from vlrc_eval.protocols.common.registry import JOB_COMMANDS

# the required arguments of each command, as typed
REQUIRED = {
    "depth": ["--gt", "g", "--pred", "p"],
    "pose": ["--gt", "g", "--pred", "p"],
    "intrinsics": ["--gt", "g", "--pred", "p"],
    "kitti-seg": ["--kitti", "k", "--pred", "p", "--model", "m.onnx"],
    "consistency": ["--kitti", "k", "--pred", "p", "--photometric"],
    "check": ["p"],
    "query": ["--kitti", "k", "--sequences", "00", "--pred", "p", "--model", "m.onnx"],
    "convert": ["--from", "npy", "s", "o"],
    "synth": ["o"],
    "merge": ["a.json", "b.json"],
    "label-agreement": ["--kitti", "k", "--lidar-labels", "l"],
    "seg3d": ["--gt", "g", "--pred", "p"],
    "inst3d": ["--gt", "g", "--pred", "p"],
    "pointmap": ["--gt", "g", "--pred", "p"],
    "scannet-seg": ["--scans", "s", "--model", "m.onnx"],
}
# options given above that are not required by the signature (a score to compute)
GIVEN = {"consistency": {"photometric"}}


class Built(Exception):
    pass


def cli_call(command, monkeypatch, capsys):
    """(args, kwargs) the CLI hands ``job_from_options`` for the required arguments only."""
    module = importlib.import_module(JOB_COMMANDS[command])
    seen = {}

    def record(*args, **kwargs):
        seen["call"] = (args, kwargs)
        raise Built

    monkeypatch.setattr(module, "job_from_options", record)
    with pytest.raises(Built):
        main([command, *REQUIRED[command], "-q"])
    capsys.readouterr()
    monkeypatch.undo()
    return module, seen["call"]


def test_every_command_with_a_job_is_covered():
    assert set(REQUIRED) == set(JOB_COMMANDS)


@pytest.mark.parametrize("command", sorted(REQUIRED))
def test_cli_and_api_build_the_same_job(command, monkeypatch, capsys):
    module, (args, kwargs) = cli_call(command, monkeypatch, capsys)
    build = module.job_from_options
    assert callable(module.run) and inspect.signature(module.run).parameters
    params = inspect.signature(build).parameters
    # what the API passes for the same command: the required values, nothing else
    required = {k: v for k, v in kwargs.items()
                if k in params and (params[k].default is inspect.Parameter.empty
                                    or k in GIVEN.get(command, ()))}
    from_cli = build(*args, **kwargs)
    from_api = build(*args, **required)
    assert from_cli == from_api, f"{command}: the CLI's defaults differ from the API's"


def test_options_are_checked_where_the_job_is_built():
    from vlrc_eval.protocols.common import options

    assert options.parse_shard("1/4") == (1, 4) and options.parse_shard(None) == (0, 1)
    assert options.parse_shard((0, 2)) == (0, 2)
    for bad in ("4/4", "a/b", "1", (-1, 2)):
        with pytest.raises(ConfigError, match="--shard"):
            options.parse_shard(bad)
    assert options.parse_size("1024x436", "--gt-size") == (1024, 436)
    assert options.parse_size((1024, 436), "--gt-size") == (1024, 436)
    with pytest.raises(ConfigError, match="--gt-size 0x5: expected WIDTHxHEIGHT"):
        options.parse_size("0x5", "--gt-size")
    assert options.parse_sequences("00,08") == ("00", "08")
    assert options.parse_sequences(["00", "02,05"]) == ("00", "02", "05")
    assert options.parse_sequences(()) is None and options.parse_sequences(None) is None
    with pytest.raises(ConfigError, match="--device: expected one of cpu, cuda"):
        options.check_choice("--device", "tpu", ("cpu", "cuda"))


def test_api_keywords_follow_the_option_table_for_strides():
    """A frame stride and a pixel stride keep their table names in the API too."""
    import inspect

    from vlrc_eval.protocols import kitti_seg, query

    assert "frame_stride" in inspect.signature(kitti_seg.job_from_options).parameters
    assert "pixel_stride" in inspect.signature(query.job_from_options).parameters
    assert "stride" not in inspect.signature(kitti_seg.job_from_options).parameters
    assert "stride" not in inspect.signature(query.job_from_options).parameters
