"""The lettuce-mj command line: light imports for light commands, one name per option."""

import subprocess
import sys

from typer.testing import CliRunner

from lettuce_mj.cli.main import app

LOADED_AFTER_SPECIES = """
import sys
from lettuce_mj.cli.main import main
sys.argv = ["lettuce-mj", "layout", "species"]
try:
    main()
except SystemExit:
    pass
print(" ".join(sorted({name.split(".")[0] for name in sys.modules})))
"""


def test_layout_species_imports_neither_rerun_nor_scipy():
    result = subprocess.run([sys.executable, "-c", LOADED_AFTER_SPECIES], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    loaded = set(result.stdout.split("\n")[-2].split())
    assert "butterhead" in result.stdout and not loaded & {"rerun", "scipy", "mujoco", "zarr"}, loaded


def test_overwrite_is_the_option_and_force_a_hidden_deprecated_alias(tmp_path):
    output = tmp_path / "bed.json"
    runner = CliRunner()
    assert runner.invoke(app, ["layout", "new", "-o", str(output)]).exit_code == 0
    again = runner.invoke(app, ["layout", "new", "-o", str(output)])
    assert again.exit_code != 0 and "pass --overwrite" in str(again.exception)
    assert runner.invoke(app, ["layout", "new", "-o", str(output), "--overwrite"]).exit_code == 0
    old = runner.invoke(app, ["layout", "new", "-o", str(output), "--force"])
    assert old.exit_code == 0 and "--force is deprecated; use --overwrite" in old.stderr
    for command in (["layout", "new"], ["layout", "export"], ["scan", "run"], ["scan", "export"]):
        shown = runner.invoke(app, [*command, "--help"], terminal_width=200).output
        assert "--overwrite" in shown and "--force" not in shown, command


def test_camera_height_m_is_the_option_and_camera_height_a_hidden_deprecated_alias(tmp_path):
    runner = CliRunner()
    shown = runner.invoke(app, ["scan", "run", "--help"], terminal_width=200).output
    assert "--camera-height-m" in shown and "--camera-height " not in shown
    missing = str(tmp_path / "none.json")
    old = runner.invoke(
        app, ["scan", "run", str(tmp_path / "s.zarr"), "-l", missing, "--camera-height", "0.3"]
    )
    assert "No such option" not in old.output and "--camera-height is deprecated" in old.stderr


def test_the_report_help_names_the_analysis_table():
    from agent.cli.main import app as agent_app

    result = CliRunner().invoke(agent_app, ["report", "--help"], terminal_width=200)
    assert result.exit_code == 0 and "with an [analysis] table" in result.output, result.output
