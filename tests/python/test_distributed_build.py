"""The build on a Dask cluster: the same memory as the serial build, and resumable when killed."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from memory_fixtures import FAST, assert_same_memory, small_dataset, snapshot

from vmserv.memory.build import build_memory
from vmserv.memory.distributed_build import build_memory_distributed, dask_client
from vmserv.memory.store import MemoryStore

#: slow: local Dask clusters of worker processes
pytestmark = pytest.mark.slow

pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return small_dataset(tmp_path_factory.mktemp("data") / "scene")[0]


@pytest.fixture(scope="module")
def serial(dataset, tmp_path_factory) -> dict:
    """Serial builds: all pairs, and the shortlist through a vocabulary-tree index."""
    root = tmp_path_factory.mktemp("serial")
    build_memory(dataset, root / "all", feature_settings=FAST)
    build_memory(dataset, root / "short", feature_settings=FAST, pairs="shortlist",
                 shortlist_k=3, index="vocabulary", descriptor_codec="uint8")  # fmt: skip
    return {"all": snapshot(root / "all"), "short": snapshot(root / "short"), "root": root}


@pytest.fixture(scope="module")
def client():
    with dask_client(workers=2) as c:
        yield c


def edges(folder: Path) -> dict:
    with MemoryStore(folder) as s:
        return s.edges(12)


def test_a_two_worker_build_is_the_serial_build(serial, dataset, tmp_path, client):
    mem = tmp_path / "mem"
    rep = build_memory_distributed(
        dataset, mem, scheduler=client.scheduler.address, feature_settings=FAST, batch_size=5
    )
    assert rep.num_images == 8 and rep.candidate_pairs == 28 and rep.new_pairs == 28
    assert_same_memory(snapshot(mem), serial["all"])  # features, pairs, matches, G
    assert edges(mem) == edges(serial["root"] / "all") and len(edges(mem)) >= 10


def test_the_shortlist_through_the_index_is_the_same_on_the_cluster(
    serial, dataset, tmp_path, client
):
    mem = tmp_path / "mem"
    rep = build_memory_distributed(
        dataset, mem, scheduler=client.scheduler.address, feature_settings=FAST,
        pairs="shortlist", shortlist_k=3, index="vocabulary", descriptor_codec="uint8",
    )  # fmt: skip
    assert rep.candidate_pairs < 28  # O(n k), not all pairs
    assert_same_memory(snapshot(mem), serial["short"])
    assert edges(mem) == edges(serial["root"] / "short")


def test_a_killed_distributed_build_resumes(serial, dataset, tmp_path, client):
    """The client is SIGKILLed after committing three pair batches; the resumed build (on the
    cluster again) equals the serial build."""
    mem = tmp_path / "mem"
    script = textwrap.dedent(
        f"""
        import os, signal, sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from memory_fixtures import FAST
        from vmserv.memory import build
        from vmserv.memory.distributed_build import DaskRunner, dask_client

        class Dying(DaskRunner):
            def map_unordered(self, fn, items):
                for k, r in enumerate(super().map_unordered(fn, items)):
                    if fn is build.match_pairs_task and k == 3:
                        os.kill(os.getpid(), signal.SIGKILL)
                    yield r

        with dask_client(scheduler={client.scheduler.address!r}) as c:
            build.build_memory({str(dataset)!r}, {str(mem)!r}, feature_settings=FAST,
                               batch_size=4, runner=Dying(c))
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()[-2000:]
    with MemoryStore(mem) as s:
        assert s.num_pairs() == 12  # three whole batches of 4, committed before the kill
        assert not s.build_state()["complete"]
    rep = build_memory_distributed(
        dataset, mem, scheduler=client.scheduler.address, feature_settings=FAST
    )
    assert rep.new_images == 0 and rep.new_pairs == 16
    assert_same_memory(snapshot(mem), serial["all"])


def test_bad_cluster_options_are_named(dataset, tmp_path):
    with pytest.raises(ValueError, match="either workers or scheduler"):
        build_memory_distributed(dataset, tmp_path / "m", workers=2, scheduler="tcp://x:1")
    with pytest.raises(ValueError, match="workers"):
        build_memory_distributed(dataset, tmp_path / "m", workers=0)
    with pytest.raises(ValueError, match="no Dask scheduler answers at tcp://127.0.0.1:9"):
        build_memory_distributed(dataset, tmp_path / "m", scheduler="tcp://127.0.0.1:9")
    assert not (tmp_path / "m").exists()


def test_the_command_line_builds_on_a_running_scheduler(serial, dataset, tmp_path, client, capsys):
    from vmserv import cli

    mem = tmp_path / "mem"
    argv = ["memory", "build", str(dataset), "--out", str(mem), "--max-points", "300",
            "--detector", "harris",
            "--scheduler", client.scheduler.address, "--quiet"]  # fmt: skip
    assert cli.main(argv) == 0
    assert "8 images (8 new" in capsys.readouterr().out
    assert_same_memory(snapshot(mem), serial["all"])
