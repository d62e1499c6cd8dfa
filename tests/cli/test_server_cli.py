"""`prehension server` options that need no running server: the config file's keys
checked against the options (unknown keys, wrong types, both spellings), `--compile-only`."""

from __future__ import annotations

import pytest


def test_server_config_low_latency_must_be_a_bool(tmp_path, run_cli):
    cfg = tmp_path / "server.toml"
    cfg.write_text('low_latency = "yes"\n')
    r = run_cli("server", "--config", cfg, "--bind-pub", "tcp://127.0.0.1:1", "--bind-cmd", "tcp://127.0.0.1:2")
    assert r.returncode == 2 and "low_latency must be true or false" in r.stderr, r.stderr


def _config(tmp_path, text: str):
    cfg = tmp_path / "server.toml"
    cfg.write_text(text)
    return cfg


def _one_line_error(r) -> str:
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    return r.stderr


def test_server_config_unknown_key_is_an_error(tmp_path, run_cli):
    cfg = _config(tmp_path, 'rate = 30\nbind_sub = "tcp://127.0.0.1:7302"\n')
    err = _one_line_error(run_cli("server", "--config", cfg))
    assert f"{cfg}: unknown key 'bind_sub'" in err and "bind_pub" in err and "[gloves]" in err, err


def test_server_config_bool_option_wants_a_toml_bool(tmp_path, run_cli):
    cfg = _config(tmp_path, 'insecure = "false"\n')  # a string: truthy, so never silently taken
    err = _one_line_error(run_cli("server", "--config", cfg))
    assert f"{cfg}: insecure must be true or false, got 'false'" in err, err


def test_server_config_number_option_wants_a_toml_number(tmp_path, run_cli):
    cfg = _config(tmp_path, 'rate = "60"\n')
    err = _one_line_error(run_cli("server", "--config", cfg))
    assert f"{cfg}: rate must be a number, got '60'" in err, err
    cfg = _config(tmp_path, "rate = -5\n")  # the option's own check (positive_float) applies too
    err = _one_line_error(run_cli("server", "--config", cfg))
    assert f"{cfg}: rate must be > 0" in err, err


def test_server_config_choices_are_the_options_choices(tmp_path, run_cli):
    cfg = _config(tmp_path, 'log-level = "loud"\n')
    err = _one_line_error(run_cli("server", "--config", cfg))
    assert f"{cfg}: log-level must be one of 'debug', 'info', 'warning', 'error', got 'loud'" in err, err


@pytest.mark.parametrize("key", ["bind_pub", "bind-pub"])
def test_server_config_takes_both_spellings(tmp_path, run_cli, key):
    # a non-loopback address without keys is refused before any socket is bound: the
    # refusal shows the file's value was read and used
    cfg = _config(tmp_path, f'{key} = "tcp://0.0.0.0:7391"\n')
    err = _one_line_error(run_cli("server", "--config", cfg))
    assert "refusing to bind tcp://0.0.0.0:7391" in err, err


def test_server_config_one_key_in_both_spellings_is_an_error(tmp_path, run_cli):
    cfg = _config(tmp_path, 'low_latency = true\nlow-latency = false\n')
    err = _one_line_error(run_cli("server", "--config", cfg))
    assert f"{cfg}: low_latency is given twice" in err, err


def test_server_compile_only_loads_the_kernels_and_exits(run_cli):
    r = run_cli("server", "--compile-only", timeout=180)
    assert r.returncode == 0, r.stderr
    assert "kernels ready" in r.stderr and "cached in " in r.stderr and "prehension-kernels-" in r.stderr
