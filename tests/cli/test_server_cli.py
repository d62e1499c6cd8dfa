"""`prehension server` options that need no running server: a config value of the
wrong type, `--compile-only`."""

from __future__ import annotations


def test_server_config_low_latency_must_be_a_bool(tmp_path, run_cli):
    cfg = tmp_path / "server.toml"
    cfg.write_text('low_latency = "yes"\n')
    r = run_cli("server", "--config", cfg, "--bind-pub", "tcp://127.0.0.1:1", "--bind-cmd", "tcp://127.0.0.1:2")
    assert r.returncode == 2 and "low_latency must be true or false" in r.stderr, r.stderr


def test_server_compile_only_loads_the_kernels_and_exits(run_cli):
    r = run_cli("server", "--compile-only", timeout=180)
    assert r.returncode == 0, r.stderr
    assert "kernels ready" in r.stderr and "cached in " in r.stderr and "prehension-kernels-" in r.stderr
