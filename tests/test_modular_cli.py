"""The modular agent from the command line: its perception per track, its program model retrained
and passed as --checkpoint, its keywords as --agent-option."""

import pytest
from typer.testing import CliRunner

from vsgm_bench.agents import make_agent
from vsgm_bench.agents.base import Track
from vsgm_bench.agents.modular.program import PROGRAM_MODEL, load_program_model
from vsgm_bench.cli import app
from vsgm_bench.cli.common import parse_agent_options, takes_perception, track_and_perception


def test_the_modular_agent_perceives_with_the_sgg_by_default_in_the_rgbd_track():
    assert takes_perception("modular") and takes_perception("vsgm") and not takes_perception("expert")
    assert track_and_perception("modular", None, "rgbd", None) == (Track.RGBD, "sgg")
    assert track_and_perception("modular", None, "oracle", None) == (Track.ORACLE, None)


def test_an_oracle_perception_modular_agent_is_refused_in_the_rgbd_track(tmp_path):
    arguments = ["run", "--agent", "modular", "--track", "rgbd", "--perception", "oracle", "--out", str(tmp_path)]
    result = CliRunner().invoke(app, arguments)
    assert result.exit_code == 2 and "segmentation" in result.output and "Traceback" not in result.output


def test_a_program_model_file_is_the_modular_agent_s_checkpoint():
    agent = make_agent("modular", checkpoint=str(PROGRAM_MODEL))
    assert agent.program_model is load_program_model(str(PROGRAM_MODEL))


def test_the_manifest_names_the_program_model_the_agent_acts_with(tmp_path):
    from vsgm_bench.core.files import file_sha256
    from vsgm_bench.evaluation.runner import checkpoint_sha256

    assert checkpoint_sha256("modular", None) == file_sha256(PROGRAM_MODEL), "the shipped program model"
    other = tmp_path / "program.npz"
    other.write_bytes(PROGRAM_MODEL.read_bytes() + b"\0")
    assert checkpoint_sha256("modular", str(other)) == file_sha256(other) != file_sha256(PROGRAM_MODEL)


def test_train_program_checks_its_output_before_training(tmp_path):
    result = CliRunner().invoke(app, ["train-program", "--out", str(tmp_path / "model.txt")])
    assert result.exit_code == 2 and "must end in .npz" in result.output


def test_agent_options_are_the_factory_s_keywords_converted_by_their_annotations():
    assert parse_agent_options("modular", ["use_prior=false", "max_steps=50"], {}) == {
        "use_prior": False,
        "max_steps": 50,
    }
    assert parse_agent_options("random", ["stop_probability=0.5", "seed=3"], {}) == {"stop_probability": 0.5, "seed": 3}
    assert parse_agent_options("modular", [], {}) == {}


@pytest.mark.parametrize(
    ("option", "error"),
    [
        ("use_prior=maybe", "use_prior=maybe: not a bool (true or false)"),
        ("max_steps=1.5", "max_steps=1.5: not an int"),
        ("nope=1", "nope: agent 'modular' has no such keyword; it takes max_steps, use_prior"),
        ("map_settings=x", "map_settings: a MapSettings cannot be given on the command line"),
        ("perception=sgg", "perception: set by its own option (--perception)"),
        ("use_prior", "'use_prior' is not KEY=VALUE"),
    ],
)
def test_a_bad_agent_option_is_a_one_line_error_before_any_episode(tmp_path, option, error):
    arguments = ["run", "--agent", "modular", "--agent-option", option, "--out", str(tmp_path / "run")]
    result = CliRunner().invoke(app, arguments)
    assert result.exit_code == 2 and error in result.output and "Traceback" not in result.output
    assert not (tmp_path / "run").exists()
