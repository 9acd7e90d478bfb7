"""grinding-fri-bridge (grinding.apps.fri_bridge): its options and its exit codes (the bridge
itself, its check against a KRC and its help: tests/hardware/test_fri_bridge.py)."""

import socket

import pytest

from grinding.apps.fri_bridge import main


def _FreePort() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("argv, message", [
    (["--port", "0", "--check", "1"], "--port must be 1..65535, got 0"),
    (["--port", "65536", "--check", "1"], "--port must be 1..65535, got 65536"),
    (["--check", "nan"], "--check must be a time > 0"),
    (["--set", "hardware.fri_port=80000", "--check", "1"], "hardware.fri_port"),
])
def test_a_bad_option_is_one_line_and_exit_2(capsys, argv, message):
    assert main(["--scenario-name", "Short", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("grinding-fri-bridge: error: ")
    assert message in err[0], err


def test_an_address_this_machine_does_not_have_cannot_be_listened_on(capsys):
    # 192.0.2.0/24 is TEST-NET-1: no interface of this machine has it.
    argv = ["--scenario-name", "Short", "--host", "192.0.2.1", "--krc-address", "192.0.2.2",
            "--check", "0.1", "--port", str(_FreePort())]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot listen on 192.0.2.1:" in err[0]


def test_the_check_reports_the_link_and_exits_1_unheard(capsys):
    port = _FreePort()
    assert main(["--scenario-name", "Short", "--check", "0.05", "--port", str(port)]) == 1
    out, err = capsys.readouterr()
    assert "FRI state" in out  # the link's report, printed whether or not the KRC was heard
    assert f"reached 127.0.0.1:{port}" in err
