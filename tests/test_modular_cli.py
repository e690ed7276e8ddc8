"""The modular agent from the command line: its perception per track, its program model retrained
and passed as --checkpoint."""

from typer.testing import CliRunner

from vsgm_bench.agents import make_agent
from vsgm_bench.agents.base import Track
from vsgm_bench.agents.modular.program import PROGRAM_MODEL, load_program_model
from vsgm_bench.cli import app
from vsgm_bench.cli.common import takes_perception, track_and_perception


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


def test_train_program_checks_its_output_before_training(tmp_path):
    result = CliRunner().invoke(app, ["train-program", "--out", str(tmp_path / "model.txt")])
    assert result.exit_code == 2 and "must end in .npz" in result.output
