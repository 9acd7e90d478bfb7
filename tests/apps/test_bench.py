"""grinding-bench (grinding.apps.bench): its command line."""

from grinding.apps.bench import main


def test_bad_arguments_exit_2(capsys):
    assert main(["--jobs", "0"]) == 2
    assert "--jobs" in capsys.readouterr().err
    assert main(["--speeds", "-5"]) == 2
