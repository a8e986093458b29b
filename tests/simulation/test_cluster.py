"""A sweep on a Dask cluster gives the local pool's numbers, byte for byte."""

from __future__ import annotations

from distributed import LocalCluster

from preflab.cli import main

SWEEP = ["simulate", "--dims", "2", "3", "--users", "2", "--iterations", "3",
         "--particles", "200", "--regret-points", "100", "--algorithms", "cmaes-ig",
         "cmaes", "infogain", "--infogain-search", "reference"]  # fmt: skip


def test_a_sweep_on_a_loopback_cluster_equals_the_local_pool(tmp_path):
    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        assert main([*SWEEP, "--cluster", cluster.scheduler_address, "--out",
                     str(tmp_path / "cluster")]) == 0  # fmt: skip
    assert main([*SWEEP, "--jobs", "2", "--out", str(tmp_path / "pool")]) == 0
    cluster_summary = (tmp_path / "cluster" / "summary.csv").read_bytes()
    assert cluster_summary == (tmp_path / "pool" / "summary.csv").read_bytes()
    assert len(cluster_summary.splitlines()) == 1 + 2 * 3 * 3  # header, dims x algorithms x metrics
    # The curves (every user, every round) agree as well.
    curves = (tmp_path / "cluster" / "curves.csv").read_bytes()
    assert curves == (tmp_path / "pool" / "curves.csv").read_bytes()


def test_a_malformed_address_is_refused(tmp_path, capsys):
    assert main([*SWEEP, "--cluster", "not an address", "--out", str(tmp_path / "y")]) == 2
    assert "could not reach the Dask scheduler at 'not an address'" in capsys.readouterr().err
