"""The four RQ2 domains, built small: the file contract, determinism, scaling, distinct items.

The small builds are made once per session (the same code path as full builds).
"""

from __future__ import annotations

import hashlib
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from preflab.domains import read_domain_file
from preflab_robots import domain as domain_file
from preflab_robots import rq2

SMALL_N = {"lunar-lander": 16, "driving": 24, "robot-face": 40, "robot-voice": 16}
SEED = 3


@pytest.fixture(scope="session")
def rq2_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with small builds of all four domains (the same code path as full builds)."""
    folder = tmp_path_factory.mktemp("rq2")
    for name, n in SMALL_N.items():
        rq2.build(name, seed=SEED, out_dir=folder, n_items=n, jobs=1)
    return folder


NAMES = ("lunar-lander", "driving", "robot-face", "robot-voice")
STIMULUS = {
    "lunar-lander": "video",
    "driving": "video",
    "robot-face": "live",
    "robot-voice": "audio",
}


def _files_digest(folder: Path) -> str:
    h = hashlib.sha256()
    for path in sorted(folder.iterdir()):
        h.update(path.name.encode() + path.read_bytes())
    return h.hexdigest()


@pytest.mark.parametrize("name", NAMES)
def test_domain_file_follows_the_contract(rq2_dir: Path, name: str) -> None:
    path = rq2_dir / f"{name}.npz"
    served = read_domain_file(path)  # exactly as the study server registers it
    n = SMALL_N[name]
    assert served.name == name and served.dim == 4 and served.n_items == n
    assert served.variants == [] and not served.synthetic
    # A study domain: clips (lander, driving), audio files (voice) or a live face.
    assert served.stimulus_kind == STIMULUS[name]
    assert served.has_clips == (name != "robot-face")
    assert served.has_media_files == (name == "robot-voice")
    built = domain_file.read(path)
    meta = built.metadata
    assert meta["seed"] == SEED and meta["format_version"] == domain_file.FORMAT_VERSION
    assert meta["stimulus"]["kind"] == STIMULUS[name]
    assert meta["paper_domain"] == rq2.get(name).title
    assert meta["generation"]["version"] == rq2.GENERATOR_VERSION
    # Robust scaling: inside the ball, median-centred, the farthest 1 % on the sphere.
    norms = np.linalg.norm(built.features, axis=1)
    scaling = meta["representation"]["scaling"]
    assert scaling["method"] == "p99-clip" and np.all(norms <= 1 + 1e-12)
    assert scaling["n_clipped"] >= 1 and norms.max() == pytest.approx(1.0)
    assert scaling["median_norm"] == pytest.approx(np.median(norms))
    assert scaling["share_in_outer_5pct"] == pytest.approx(np.mean(norms >= 0.95))
    # Items differ: no two share a feature vector, and the features are not degenerate.
    assert len(np.unique(built.features.round(12), axis=0)) == n
    assert np.linalg.matrix_rank(built.features - built.features.mean(axis=0)) == 4


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_gives_the_same_bytes_and_another_seed_other_items(
    rq2_dir: Path, tmp_path: Path, name: str
) -> None:
    n = SMALL_N[name]
    again = rq2.build(name, seed=SEED, out_dir=tmp_path / "again", n_items=n)
    assert again.path.read_bytes() == (rq2_dir / f"{name}.npz").read_bytes()
    if name == "robot-voice":
        files = rq2.sidecar_dir(tmp_path / "again", name)
        assert _files_digest(files) == _files_digest(rq2.sidecar_dir(rq2_dir, name))
    other = rq2.build(name, seed=SEED + 1, out_dir=tmp_path / "other", n_items=n)
    assert other.domain.features.tobytes() != again.domain.features.tobytes()


def test_lunar_lander_items_replay_from_the_stored_actions(rq2_dir: Path) -> None:
    import gymnasium as gym

    from preflab_robots.rq2 import lander

    built = domain_file.read(rq2_dir / "lunar-lander.npz")
    meta = built.metadata
    states, actions = built.trajectories, built.extras["actions"]
    lengths, returns = built.extras["lengths"], built.extras["returns"]
    assert states is not None and states.shape == (len(lengths), 600, 8)
    assert built.parameters is not None and built.parameters.shape == (len(lengths), 36)
    env = gym.make(meta["generation"]["env_id"], max_episode_steps=600)
    for i in (0, len(lengths) - 1):
        env.reset(seed=meta["generation"]["env_seed"])
        total = 0.0
        for t in range(int(lengths[i])):
            obs, reward, terminated, truncated, _ = env.step(int(actions[i, t]))
            total += float(reward)
            if t + 1 < lengths[i]:
                assert np.allclose(obs, states[i, t + 1], atol=1e-6)
        assert terminated or truncated
        assert total == pytest.approx(returns[i])
        assert np.all(actions[i, lengths[i] :] == lander.NO_ACTION)
        # The policy in parameters[i] flies the same episode.
        run = lander.rollout(env, built.parameters[i], meta["generation"]["env_seed"])
        assert np.array_equal(run.actions, actions[i])
    # The representation is the random network's output on the stored trajectory.
    network = lander.BehaviourNetwork.from_seed(meta["seed"])
    assert network.digest() == meta["representation"]["weights_sha256"]
    assert meta["generation"]["archive_elites"] >= len(lengths)


def test_driving_follows_its_dynamics_and_keeps_only_valid_drives(rq2_dir: Path) -> None:
    from preflab_robots.rq2 import driving

    built = domain_file.read(rq2_dir / "driving.npz")
    states, actions = built.trajectories, built.extras["actions"]
    assert states is not None and states.shape[1:] == (200, 8) and actions.shape[1:] == (200, 2)
    assert np.array_equal(driving.simulate(actions), states)
    dt = 1 / 30
    x, y, theta, v = (states[:, :, k] for k in range(4))
    assert np.allclose(np.diff(x, axis=1), dt * v[:, :-1] * np.cos(theta[:, :-1]))
    assert np.allclose(np.diff(y, axis=1), dt * v[:, :-1] * np.sin(theta[:, :-1]))
    assert np.allclose(np.diff(theta, axis=1), dt * actions[:, :-1, 0])
    assert np.allclose(np.diff(v, axis=1), dt * actions[:, :-1, 1])
    assert all(driving.rejection(s) is None for s in states)
    assert np.all(np.abs(actions[:, :, 0]) <= driving.OMEGA_MAX)
    gen = built.metadata["generation"]
    assert gen["attempts"] == len(states) + sum(gen["rejected"].values())
    rep = built.metadata["representation"]
    assert rep["kind"] == "vae" and 0 <= rep["reconstruction_error"] < 1
    assert min(rep["kl_per_dim"]) > 0.05  # every latent dimension carries information
    # A drive off the road and one through the other car are refused.
    straight = np.zeros((200, 2))
    assert driving.rejection(driving.simulate(straight)) is None
    veer = straight.copy()
    veer[:, 0] = -driving.OMEGA_MAX
    assert driving.rejection(driving.simulate(veer)) == "off_road"
    crash = driving.simulate(straight)
    crash[100, :2] = crash[100, 4:6] + [-2.0, 0.5]  # 2 m behind, half a metre aside: overlap
    assert driving.rejection(crash) == "collision"
    slow = driving.simulate(np.tile([0.0, -3.0], (200, 1)))
    assert driving.rejection(slow) == "speed"


def test_robot_faces_vary_four_pylips_parameters_within_their_bounds(rq2_dir: Path) -> None:
    from preflab_robots.rq2 import face

    built = domain_file.read(rq2_dir / "robot-face.npz")
    meta = built.metadata
    bounds = face.appearance_bounds()
    names = meta["parameter_names"]
    assert len(names) == 4 and set(names) <= set(bounds)
    values = built.parameters
    assert values is not None and values.shape == (built.n_items, 4)
    for j, name in enumerate(names):
        lo, hi = bounds[name]
        assert np.all((lo <= values[:, j]) & (values[:, j] <= hi))
    fixed = meta["stimulus"]["fixed_parameters"]
    assert fixed == face.default_face() and "background_color" in fixed
    # The default face has no nose, so a nose parameter alone would be an invisible axis.
    assert fixed["nose_width"] == 0 and fixed["nose_height"] == 0
    nose = {"nose_vertical_position", "nose_width", "nose_height"}
    assert set(meta["generation"]["excluded_parameters"]) == nose
    assert not nose & set(names)
    # Features are the parameters, affinely: larger value, larger feature (unclipped items).
    inside = np.linalg.norm(built.features, axis=1) < 1 - 1e-9
    for j in range(4):
        order = np.argsort(values[inside, j])
        assert np.all(np.diff(built.features[inside][order, j]) > 0)


def test_face_stills_are_pylips_drawings_that_differ_between_items(
    rq2_dir: Path, tmp_path: Path
) -> None:
    from PIL import Image

    from preflab_robots.rq2 import face_stills

    built = domain_file.read(rq2_dir / "robot-face.npz")
    stills = face_stills.write_stills(built, tmp_path)
    assert len(stills) == 4
    images = [np.asarray(Image.open(p).convert("RGB")) for p in stills[:2]]
    assert all(im.shape == (face_stills.HEIGHT, face_stills.WIDTH, 3) for im in images)
    background = np.array([0xD7, 0xE4, 0xF5])  # PyLips' default background colour
    for im in images:
        drawn = np.any(im != background, axis=2).mean()
        assert 0.02 < drawn < 0.5  # a face on the background, not a blank or broken page
    assert np.mean(np.any(images[0] != images[1], axis=2)) > 0.01  # the two faces differ
    # Every sampled parameter is a visible axis: its two bounds draw different faces.
    fixed = built.metadata["stimulus"]["fixed_parameters"]
    for name, (lo, hi) in built.metadata["parameter_ranges"].items():
        ends = [
            np.asarray(
                Image.open(face_stills.render({**fixed, name: v}, tmp_path / f"{name}{v}.png"))
            )
            for v in (lo, hi)
        ]
        assert np.mean(np.any(ends[0] != ends[1], axis=2)) > 0.001, name


def test_robot_voices_are_wavs_beside_the_file_and_embed_to_four_pca_components(
    rq2_dir: Path,
) -> None:
    import soundfile

    built = domain_file.read(rq2_dir / "robot-voice.npz")
    meta = built.metadata
    files = meta["stimulus"]["files"]
    folder = rq2_dir / files["directory"]
    wavs = sorted(folder.glob("*.wav"))
    assert files["count"] == len(wavs) == built.n_items
    assert wavs[0].name == "00000.wav"
    digest = hashlib.sha256()
    for path in wavs:
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    assert digest.hexdigest() == files["sha256"]
    samples, rate = soundfile.read(io.BytesIO(wavs[0].read_bytes()))
    assert rate == 22050 and samples.ndim == 1 and len(samples) / rate > 1.0
    assert np.std(samples) > 0.01  # speech, not silence
    embeddings = built.extras["embeddings"]
    assert embeddings.shape == (built.n_items, 256)
    assert np.allclose(np.linalg.norm(embeddings, axis=1), 1.0, atol=1e-4)
    rep = meta["representation"]
    assert rep["pca_from_dim"] == 256 and len(rep["explained_variance_ratio"]) == 4
    assert 0 < sum(rep["explained_variance_ratio"]) < 1
    gen = meta["generation"]
    params = built.parameters
    assert params is not None and np.all(params[:, 0] < len(gen["accents"]))
    assert np.all((params[:, 2] >= 0) & (params[:, 2] <= 99))
    # Distinct voice parameters give distinct sounds.
    assert len({p.read_bytes() for p in wavs}) == len(wavs)


def test_build_command_shows_progress_and_names_bad_input(tmp_path: Path) -> None:
    command = [sys.executable, "-m", "preflab.cli", "domains", "build"]
    done = subprocess.run(
        [*command, "robot-face", "--seed", "1", "--n-items", "30", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "robot-face: 30 items" in done.stdout and "p99-clip scaling" in done.stdout
    assert "robot-face: sampling faces" in done.stderr and "30/30" in done.stderr  # the bar
    meta = json.loads(str(np.load(tmp_path / "robot-face.npz")["metadata"][()]))
    assert meta["n_items"] == 30 and meta["seed"] == 1
    small = subprocess.run(
        [*command, "driving", "--n-items", "3", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert small.returncode == 2 and "--n-items must be at least 12 for driving" in small.stderr
    unknown = subprocess.run(
        [*command, "mars-rover", "--out", str(tmp_path)], capture_output=True, text=True, timeout=60
    )
    assert unknown.returncode == 2 and "invalid choice: 'mars-rover'" in unknown.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["robot-face.npz"]


@pytest.mark.parametrize(
    ("name", "renderer"), [("lunar-lander", "lunar-lander"), ("driving", "driving")]
)
def test_lander_and_driving_clips_render_through_their_plugins(
    rq2_dir: Path, tmp_path: Path, name: str, renderer: str
) -> None:
    from preflab_robots.clips import ClipService
    from preflab_robots.render import RenderSettings, ffmpeg_exe

    built = domain_file.read(rq2_dir / f"{name}.npz")
    assert built.metadata["clip_renderer"] == renderer
    # The two most different items (QD elites can differ in a last action alone).
    t = built.trajectories
    gaps = np.abs(t[:, None] - t[None]).max(axis=(2, 3))
    pair = [int(i) for i in np.unravel_index(gaps.argmax(), gaps.shape)]
    settings = RenderSettings(width=96, height=64, fps=10)
    with ClipService(cache_dir=tmp_path, domains_dir=rq2_dir, settings=settings) as service:
        clips = [service.clip_path(name, "any-task", i) for i in pair]
    frames = [
        np.frombuffer(
            subprocess.run(
                [ffmpeg_exe(), "-v", "error", "-i", str(c), "-f", "rawvideo",
                 "-pix_fmt", "rgb24", "-"],
                capture_output=True, check=True,
            ).stdout,
            dtype=np.uint8,
        ).reshape(-1, 64, 96, 3)
        for c in clips
    ]  # fmt: skip
    if name == "driving":
        assert all(len(f) == 200 // 3 + 1 for f in frames)  # 200 states at 30 Hz -> 10 fps
    for f in frames:
        assert len(f) >= 5
        assert np.abs(f[0].astype(int) - f[-1].astype(int)).mean() > 0.5  # something moves
    assert clips[0].read_bytes() != clips[1].read_bytes()


def test_voices_are_served_as_audio_and_faces_carry_their_live_parameters(rq2_dir: Path) -> None:
    voices = read_domain_file(rq2_dir / "robot-voice.npz")
    assert voices.mime_type == "audio/wav" and voices.media_extension == "wav"
    assert voices.media_file(3).name == "00003.wav" and voices.media_file(3).is_file()
    faces = read_domain_file(rq2_dir / "robot-face.npz")
    built = domain_file.read(rq2_dir / "robot-face.npz")
    assert faces.live_renderer == "pylips-face"
    assert faces.live_parameter_names == built.metadata["parameter_names"]
    assert faces.live_parameters(5) == pytest.approx(list(built.parameters[5]))
    assert faces.live_options is not None
    assert faces.live_options["fixed_parameters"] == built.metadata["stimulus"]["fixed_parameters"]


def test_the_rq2_online_protocol_validates_on_the_four_domains(
    rq2_dir: Path, tmp_path: Path, sqlite_database_url: str
) -> None:
    from factories import REPO, Researcher, app_client, make_settings

    # Study creation runs a short simulated trial of every algorithm on every block's domain.
    settings = make_settings(sqlite_database_url, tmp_path, domains_dir=rq2_dir)
    with app_client(settings) as client:
        researcher = Researcher(client)
        protocol = (REPO / "study_protocols" / "rq2-online.yaml").read_text()
        study = researcher.create_study(protocol)
        assert study["protocol_name"] == "rq2-online"
        listed = {d["name"]: d for d in researcher.get("/api/v1/domains").json()}
        assert {name: listed[name]["stimulus_kind"] for name in NAMES} == STIMULUS
        assert listed["robot-face"]["live_renderer"] == "pylips-face"
