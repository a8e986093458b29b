"""Hostile domain files and import inputs: refused quickly, as a listed problem, never a crash.

Every server worker reads every domain file at start, and a domain file may
come from anywhere (a download, a colleague). A ``.npz`` is a zip archive, so a
few megabytes can inflate to gigabytes, and a ``.npy`` header alone decides
how much numpy allocates. No test here allocates more than a few megabytes: the
bombs declare sizes they do not hold, or the limits are lowered.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import struct
import time
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from preflab.domains import DomainRegistry, files, read_domain_file, synthetic_domain
from preflab.domains import write_domain_file as write_server_domain
from preflab.errors import DomainError
from preflab_robots import domain as domain_file


def npy_bytes(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, array, allow_pickle=False)
    return buffer.getvalue()


def forged_npy(shape: tuple[int, ...], descr: str = "<f8", data: bytes = b"\0" * 64) -> bytes:
    """A .npy whose header declares ``shape`` of ``descr`` but which holds only ``data``."""
    buffer = io.BytesIO()
    header = {"descr": descr, "fortran_order": False, "shape": shape}
    np.lib.format.write_array_header_1_0(buffer, header)
    return buffer.getvalue() + data


def metadata_of(n: int, d: int, name: str = "bomb") -> dict[str, Any]:
    return {"name": name, "dim": d, "n_items": n, "variants": [], "synthetic": True,
            "has_clips": False}  # fmt: skip


def write_npz(path: Path, members: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return path


def declare_size(path: Path, member: str, size: int) -> None:
    """Make the zip entry ``member`` claim to inflate to ``size`` bytes (as a zip bomb's does)."""
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo(member)
        start = archive.start_dir
    struct.pack_into("<I", data, info.header_offset + 22, size)  # the local header
    at = start
    while data[at : at + 4] == b"PK\x01\x02":  # the central directory, which readers trust
        name_len, extra_len, comment_len = struct.unpack_from("<HHH", data, at + 28)
        if data[at + 46 : at + 46 + name_len].decode() == member:
            struct.pack_into("<I", data, at + 24, size)
        at += 46 + name_len + extra_len + comment_len
    path.write_bytes(bytes(data))
    with zipfile.ZipFile(path) as archive:
        assert archive.getinfo(member).file_size == size


def good_domain_file(folder: Path, name: str = "bomb") -> Path:
    domain = synthetic_domain(3, n_items=50, seed=1, name=name)
    return write_server_domain(domain, folder / f"{name}.npz")


def refused(path: Path, *fragments: str) -> str:
    """Both readers refuse ``path`` quickly with a message holding ``fragments``."""
    start = time.perf_counter()
    with pytest.raises(DomainError) as info:
        read_domain_file(path)
    with pytest.raises(domain_file.DomainFileError) as robots_info:
        domain_file.read(path)
    assert time.perf_counter() - start < 2
    for message in (info.value.message, str(robots_info.value)):
        assert str(path) in message, message
        assert all(f in message for f in fragments), message
    return info.value.message


# ------------------------------------------------------------ domain files


def test_a_member_that_declares_gigabytes_is_refused_before_it_is_inflated(
    tmp_path: Path,
) -> None:
    path = good_domain_file(tmp_path)
    declare_size(path, "features.npy", 3_200_000_000)
    message = refused(path, "features.npy", "3.2 GB")
    assert "512 MiB" in message, message
    with pytest.raises(DomainError, match=r"features\.npy"):
        DomainRegistry(tmp_path, plugins=False)


def test_a_header_that_declares_more_than_the_limit_is_refused_before_numpy_allocates(
    tmp_path: Path,
) -> None:
    meta = np.array(json.dumps(metadata_of(10**11, 4)))
    path = write_npz(
        tmp_path / "bomb.npz",
        {"features.npy": forged_npy((10**11, 4)), "metadata.npy": npy_bytes(meta)},
    )
    refused(path, "features.npy", "(100000000000, 4)", "3.2 TB")


def test_a_header_that_declares_more_data_than_the_member_holds_is_refused(
    tmp_path: Path,
) -> None:
    meta = np.array(json.dumps(metadata_of(1000, 4)))
    path = write_npz(
        tmp_path / "bomb.npz",
        {"features.npy": forged_npy((1000, 4)), "metadata.npy": npy_bytes(meta)},
    )
    refused(path, "features.npy", "holds only")


@pytest.mark.parametrize(
    ("descr", "words"),
    [("|O", "Python objects"), ([("a", "<f8"), ("b", "<i8")], "records"), ("<M8[s]", "datetime")],
)
def test_arrays_of_objects_or_records_are_refused_from_their_header(
    tmp_path: Path, descr: Any, words: str
) -> None:
    meta = np.array(json.dumps(metadata_of(2, 1)))
    path = write_npz(
        tmp_path / "bomb.npz",
        {"features.npy": forged_npy((2, 1), descr), "metadata.npy": npy_bytes(meta)},
    )
    refused(path, "features.npy", words)


def test_a_member_that_is_not_an_array_is_refused(tmp_path: Path) -> None:
    path = good_domain_file(tmp_path)
    with zipfile.ZipFile(path, "a") as archive:
        archive.writestr("run.sh", b"#!/bin/sh\n")
    refused(path, "run.sh", "not a .npy array")


def test_a_real_zip_bomb_is_refused_under_a_lowered_limit_before_it_is_read(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # 8 MiB of zeros deflate to a few KiB: the attack's 3.2 GB in 3.2 MB, scaled down.
    features = np.zeros((2**17, 8))
    path = write_npz(
        tmp_path / "bomb.npz",
        {"features.npy": npy_bytes(features), "metadata.npy": npy_bytes(np.array("{}"))},
    )
    assert path.stat().st_size < 100_000
    monkeypatch.setattr(files, "MAX_ARRAY_BYTES", 2**20)
    refused(path, "features.npy", "8.4 MB", "1 MiB")
    monkeypatch.setattr(files, "MAX_ARRAY_BYTES", 2**30)
    monkeypatch.setattr(files, "MAX_DOMAIN_BYTES", 4 * 2**20)
    refused(path, "8.4 MB", "in all", "4 MiB")


def test_metadata_problems_are_found_before_the_features_are_read(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    features = np.zeros((2**17, 8))
    path = write_npz(
        tmp_path / "bomb.npz",
        {"features.npy": npy_bytes(features), "metadata.npy": npy_bytes(np.array("{}"))},
    )
    read: list[str] = []
    original = np.lib.npyio.NpzFile.__getitem__

    def spy(self: Any, key: str) -> Any:
        read.append(key)
        return original(self, key)

    monkeypatch.setattr(np.lib.npyio.NpzFile, "__getitem__", spy)
    with pytest.raises(DomainError, match="metadata lacks"):
        read_domain_file(path)
    assert "features" not in read, read
    # Metadata that disagrees with the features' declared shape, likewise.
    meta = np.array(json.dumps(metadata_of(100, 8)))
    write_npz(path, {"features.npy": npy_bytes(features), "metadata.npy": npy_bytes(meta)})
    read.clear()
    with pytest.raises(DomainError, match=r"n_items=100 but features have shape \(131072, 8\)"):
        read_domain_file(path)
    assert "features" not in read, read


def test_domains_list_names_the_bomb_instead_of_a_traceback(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from preflab.cli import main

    path = good_domain_file(tmp_path)
    declare_size(path, "features.npy", 3_200_000_000)
    monkeypatch.setenv("PREFLAB_DOMAINS_DIR", str(tmp_path))
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(["domains", "list"])
    assert code == 2 and "features.npy" in err.getvalue() and "Traceback" not in err.getvalue()


def test_shipped_format_files_still_read(tmp_path: Path) -> None:
    # Both writers' files, with extras and trajectories, stay well inside the limits.
    path = good_domain_file(tmp_path, "plain")
    assert read_domain_file(path).n_items == 50
    rng = np.random.default_rng(0)
    domain = domain_file.Domain(
        features=rng.uniform(-0.4, 0.4, (20, 4)),
        trajectories=rng.normal(size=(20, 30, 3)),
        metadata={
            **metadata_of(20, 4, "robot"),
            "robot": "test",
            "description": "d",
            "duration_s": 1.0,
            "frame_rate": 30,
            "joint_names": ["a", "b", "c"],
            "seed": 0,
            "representation": {"kind": "test"},
        },
        extras={"lengths": np.arange(20)},
    )
    written = domain_file.write(tmp_path / "robot.npz", domain)
    loaded = domain_file.read(written)
    assert loaded.trajectories is not None and loaded.extras["lengths"].shape == (20,)
    assert read_domain_file(written).n_items == 20


# ------------------------------------------------------------ preflab domains import


def run_import(*argv: str) -> tuple[int, str]:
    from preflab.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(["domains", "import", *argv])
    return code, err.getvalue()


def png(path: Path, shade: int) -> None:
    from PIL import Image

    Image.new("RGB", (8, 8), (shade, 80, 120)).save(path)


def image_recordings(folder: Path, n: int = 4) -> list[str]:
    media = folder / "media"
    media.mkdir(parents=True)
    for i in range(n):
        png(media / f"take-{i}.png", 40 * i)
    np.save(folder / "features.npy", np.random.default_rng(3).uniform(-0.5, 0.5, (n, 3)))
    (folder / "ids.txt").write_text("".join(f"take-{i}\n" for i in range(n)))
    return [
        "lab-takes", "--features", str(folder / "features.npy"), "--media", str(media),
        "--ids", str(folder / "ids.txt"), "--out", str(folder / "domains"),
    ]  # fmt: skip


def nothing_registered(folder: Path) -> None:
    domains = folder / "domains"
    assert not domains.exists() or list(domains.iterdir()) == []


def test_a_features_file_whose_header_declares_terabytes_is_a_listed_problem(
    tmp_path: Path,
) -> None:
    args = image_recordings(tmp_path)
    (tmp_path / "features.npy").write_bytes(forged_npy((10**11, 4)))
    start = time.perf_counter()
    code, err = run_import(*args)
    assert time.perf_counter() - start < 5
    assert code == 2 and "nothing was registered" in err, err
    assert "features.npy" in err and "(100000000000, 4)" in err and "3.2 TB" in err, err
    nothing_registered(tmp_path)


def test_running_out_of_memory_while_importing_is_a_listed_problem(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    args = image_recordings(tmp_path)

    def no_memory(*args: Any, **kwargs: Any) -> Any:
        raise MemoryError

    monkeypatch.setattr(np, "load", no_memory)
    code, err = run_import(*args)
    assert code == 2 and "features.npy" in err and "memory" in err, err
    monkeypatch.undo()

    from preflab_robots import representation

    monkeypatch.setattr(representation, "learn", no_memory)
    code, err = run_import(*args, "--represent", "pca", "--dim", "2")
    assert code == 2 and "nothing was registered" in err and "memory" in err, err
    nothing_registered(tmp_path)


def test_a_media_symlink_to_a_file_outside_the_folder_is_refused(tmp_path: Path) -> None:
    args = image_recordings(tmp_path)
    secret = tmp_path / "elsewhere" / "private.png"
    secret.parent.mkdir()
    png(secret, 250)
    media = tmp_path / "media"
    (media / "take-3.png").unlink()
    (media / "take-3.png").symlink_to(secret)
    code, err = run_import(*args)
    assert code == 2 and "nothing was registered" in err, err
    assert "take-3.png" in err and "outside" in err, err
    nothing_registered(tmp_path)


def test_a_media_symlink_within_the_folder_is_imported(tmp_path: Path) -> None:
    # Two items may share one recording: a link to a file beside it copies that file.
    args = image_recordings(tmp_path)
    media = tmp_path / "media"
    (media / "take-3.png").unlink()
    (media / "take-3.png").symlink_to("take-1.png")
    code, err = run_import(*args)
    assert code == 0, err
    copied = tmp_path / "domains" / "lab-takes.files"
    assert (copied / "3.png").read_bytes() == (media / "take-1.png").read_bytes()
    assert not (copied / "3.png").is_symlink()


def test_a_parquet_table_larger_than_the_limit_is_refused_from_its_footer(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    args = image_recordings(tmp_path)
    values = np.random.default_rng(0).uniform(-0.5, 0.5, (4, 3))
    pq.write_table(pa.table({k: values[:, j] for j, k in enumerate("abc")}), tmp_path / "f.parquet")
    args[2] = str(tmp_path / "f.parquet")
    monkeypatch.setattr(files, "MAX_ARRAY_BYTES", 64)
    code, err = run_import(*args)
    assert code == 2 and "f.parquet" in err and "4 rows" in err and "64 B" in err, err
    monkeypatch.undo()
    assert run_import(*args)[0] == 0


# ------------------------------------------------------------ a lab's MuJoCo model

ARM_XML = """\
<mujoco model="arm">
  <compiler angle="radian"/>
  <worldbody>
    <camera name="side" pos="0 -1.2 0.4" xyaxes="1 0 0 0 0.3 1"/>
    <body name="upper" pos="0 0 0.1">
      <joint name="shoulder" type="hinge" axis="0 1 0" range="-1.5 1.5"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
    </body>
  </worldbody>
</mujoco>
"""


def arm_args(folder: Path) -> list[str]:
    model = folder / "arm" / "arm.xml"
    model.parent.mkdir(parents=True)
    model.write_text(ARM_XML)
    t = np.linspace(0, 1, 10)[None, :, None]
    np.save(folder / "trajectories.npy", np.linspace(-1, 1, 8)[:, None, None] * np.sin(t * 3))
    return [
        "lab-arm", "--trajectories", str(folder / "trajectories.npy"), "--mjcf", str(model),
        "--joints", "shoulder", "--duration", "2", "--dim", "1",
        "--out", str(folder / "domains"),
    ]  # fmt: skip


def test_mujoco_trajectories_whose_header_declares_terabytes_are_a_listed_problem(
    tmp_path: Path,
) -> None:
    args = arm_args(tmp_path)
    (tmp_path / "trajectories.npy").write_bytes(forged_npy((10**9, 600, 6)))
    code, err = run_import(*args)
    assert code == 2 and "nothing was registered" in err, err
    assert "trajectories.npy" in err and "(1000000000, 600, 6)" in err, err
    nothing_registered(tmp_path)


def test_a_model_folder_symlink_to_a_file_outside_it_is_refused(tmp_path: Path) -> None:
    args = arm_args(tmp_path)
    secret = tmp_path / "secret.txt"
    secret.write_text("not for the domain folder")
    (tmp_path / "arm" / "texture.png").symlink_to(secret)
    code, err = run_import(*args)
    assert code == 2 and "texture.png" in err and "outside" in err, err
    nothing_registered(tmp_path)
    os.unlink(tmp_path / "arm" / "texture.png")
    code, err = run_import(*args)
    assert code == 0, err
