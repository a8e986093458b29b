"""Robot voice design: espeak-ng voices, a pre-trained speaker encoder, PCA to R^4.

The paper's domain samples voices of the XTTS multi-speaker TTS model, takes
their 512-D speaker embeddings and reduces them to R^4 by PCA. XTTS's
weights cannot be downloaded here, so PrefLab keeps the pipeline and swaps
both models for ones that install offline from the registries:

* **Voices**: Debian's ``espeak-ng`` (formant synthesis). Each voice is a
  sampled combination of an English accent (espeak-ng's ``gmw/en*`` voices),
  a voice variant (espeak-ng's ``!v/`` variants: timbre, breathiness,
  formant shifts), a pitch (``-p`` 0-99) and a speed (``-s`` 130-210 words
  per minute), speaking one fixed sentence.
* **Embedding**: Resemblyzer's GE2E speaker encoder (256-D, weights shipped
  inside the ``resemblyzer`` wheel), after its own preprocessing (resampling
  to 16 kHz, volume normalisation, trimming long silences).
* **Reduction**: PCA 256 -> 4 over the collection (scikit-learn).

So the items are espeak-ng voices, not XTTS voices (more robotic, less
varied in timbre), and the space is a 256-D GE2E embedding's principal
subspace, not XTTS's 512-D one. Every WAV is kept beside the domain file.
"""

from __future__ import annotations

import io
import subprocess
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from preflab_robots.rq2.base import DIM, Generated, Progress, require_modules, require_program

SENTENCE = "Hello! I am your robot assistant. How can I help you today?"
PITCH_RANGE = (0, 99)  # espeak-ng -p
SPEED_RANGE = (130, 210)  # espeak-ng -s, words per minute
MIN_SPEECH_S = 1.0  # after trimming silences; shorter output is a failed synthesis
PARAMETER_NAMES = ("accent", "variant", "pitch", "speed_wpm")


def _espeak() -> str:
    return require_program("robot-voice", "espeak-ng", "espeak-ng")


def espeak_version() -> str:
    out = subprocess.run([_espeak(), "--version"], capture_output=True, text=True, check=True)
    # "eSpeak NG text-to-speech: 1.51  Data at: /usr/lib/..." -> the version alone (the data
    # path differs between machines and would make the same build differ byte for byte).
    return out.stdout.split("Data at")[0].strip()


def _voice_files(selector: str, prefix: str) -> list[str]:
    """Voice file names (e.g. ``gmw/en-GB-scotland``) listed by ``espeak-ng --voices=...``."""
    out = subprocess.run(
        [_espeak(), f"--voices={selector}"], capture_output=True, text=True, check=True
    ).stdout
    files = []
    for line in out.splitlines()[1:]:
        fields = line.split()
        # Columns: Pty Language Age/Gender VoiceName File [Other Languages]
        if len(fields) >= 5 and fields[4].startswith(prefix):
            files.append(fields[4])
    return sorted(set(files))


def accents() -> list[str]:
    """espeak-ng's own English voices (``gmw/en...``), not the MBROLA ones it lists."""
    return [f.split("/", 1)[1] for f in _voice_files("en", "gmw/en")]


def variants() -> list[str]:
    return [f.split("/", 1)[1] for f in _voice_files("variant", "!v/")]


def synthesise(accent: str, variant: str, pitch: int, speed: int) -> bytes:
    """The WAV bytes of SENTENCE in this voice (espeak-ng is deterministic)."""
    with tempfile.TemporaryDirectory() as tmp:
        wav = Path(tmp) / "voice.wav"
        subprocess.run(
            [_espeak(), "-v", f"{accent}+{variant}", "-p", str(pitch), "-s", str(speed),
             "-w", str(wav), SENTENCE],
            check=True, capture_output=True, timeout=60,
        )  # fmt: skip
        return wav.read_bytes()


def generate(n_items: int, *, seed: int, jobs: int = 1, progress: Progress) -> Generated:
    require_modules("robot-voice", "resemblyzer", "torch", "soundfile")
    seconds: dict[str, float] = {}
    started = time.perf_counter()
    accent_list, variant_list = accents(), variants()
    if not accent_list or not variant_list:
        raise RuntimeError("espeak-ng lists no English voices or no variants")
    rng = np.random.default_rng([seed, 0x7015])
    draws = np.column_stack(
        [
            rng.integers(len(accent_list), size=n_items),
            rng.integers(len(variant_list), size=n_items),
            rng.integers(PITCH_RANGE[0], PITCH_RANGE[1] + 1, size=n_items),
            rng.integers(SPEED_RANGE[0], SPEED_RANGE[1] + 1, size=n_items),
        ]
    )
    progress.stage("robot-voice: synthesising", n_items)

    def one(row: np.ndarray) -> bytes:
        a, v, p, s = (int(x) for x in row)
        wav = synthesise(accent_list[a], variant_list[v], p, s)
        progress.advance(1)
        return wav

    with ThreadPoolExecutor(max(1, jobs)) as pool:
        wavs = list(pool.map(one, draws))  # ordered: the same files whatever the job count
    seconds["synthesise_s"] = time.perf_counter() - started

    started = time.perf_counter()
    embeddings, speech_s = embed(wavs, progress=progress)
    seconds["embed_s"] = time.perf_counter() - started
    short = speech_s < MIN_SPEECH_S
    if short.any():
        bad = [int(i) for i in np.flatnonzero(short)[:5]]
        raise RuntimeError(f"espeak-ng produced almost no speech for voices {bad}")

    from sklearn.decomposition import PCA
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        pca = PCA(n_components=DIM, svd_solver="full").fit(embeddings)
        codes = pca.transform(embeddings)
    import resemblyzer

    files = {f"{i:05d}.wav": wav for i, wav in enumerate(wavs)}
    metadata: dict[str, Any] = {
        "robot": "robot voice (espeak-ng formant synthesis)",
        "description": (
            f'A robot voice says "{SENTENCE}"; voices differ in accent, timbre variant, pitch '
            "and speed."
        ),
        "duration_s": float(np.median(speech_s)),
        "representation": {
            "kind": "speaker-embedding-pca",
            "encoder": "Resemblyzer GE2E VoiceEncoder (256-D, weights in the wheel)",
            "encoder_version": getattr(resemblyzer, "__version__", "0.1.4"),
            "input": "resemblyzer.preprocess_wav of each WAV (16 kHz, volume, silences)",
            "pca_from_dim": int(embeddings.shape[1]),
            "explained_variance_ratio": [float(v) for v in pca.explained_variance_ratio_],
            "reconstruction_error": float(1 - pca.explained_variance_ratio_.sum()),
            "paper": "XTTS speaker embeddings (512-D) reduced by PCA; not available offline",
        },
        "generation": {
            "sentence": SENTENCE,
            "espeak_ng": espeak_version(),
            "accents": accent_list,
            "variants": variant_list,
            "pitch_range": list(PITCH_RANGE),
            "speed_range_wpm": list(SPEED_RANGE),
            "speech_seconds_median": float(np.median(speech_s)),
            "speech_seconds_range": [float(speech_s.min()), float(speech_s.max())],
        },
        "parameter_names": list(PARAMETER_NAMES),
        "has_clips": True,
        "stimulus_kind": "audio",
        "stimulus": {
            "kind": "audio",
            "renderer": None,
            "format": "WAV, 16-bit PCM mono, espeak-ng's 22,050 Hz",
            "source": (
                "stimulus.files.directory/<id:05d>.wav beside the domain file; "
                "re-synthesise with espeak-ng -v <accent>+<variant> -p <pitch> -s <speed> "
                "from parameters[i] (accent, variant as indices into generation.accents/variants)"
            ),
        },
    }
    return Generated(
        codes=codes,
        metadata=metadata,
        parameters=draws.astype(np.float64),
        extras={"embeddings": embeddings},
        sidecar=files,
        seconds=seconds,
    )


def embed(wavs: list[bytes], *, progress: Progress) -> tuple[np.ndarray, np.ndarray]:
    """Speaker embeddings (n, 256) and seconds of speech after trimming, one per WAV."""
    import warnings

    import soundfile
    import torch

    with warnings.catch_warnings():
        # webrtcvad (a resemblyzer dependency) imports the deprecated pkg_resources.
        warnings.simplefilter("ignore")
        from resemblyzer import VoiceEncoder, preprocess_wav
        from resemblyzer.hparams import sampling_rate

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one thread: the same WAVs give the same embeddings
    try:
        encoder = VoiceEncoder("cpu", verbose=False)
        out = np.empty((len(wavs), 256))
        speech = np.empty(len(wavs))
        progress.stage("robot-voice: embedding", len(wavs))
        for i, wav in enumerate(wavs):
            samples, rate = soundfile.read(io.BytesIO(wav), dtype="float32")
            processed = preprocess_wav(samples, source_sr=rate)
            speech[i] = len(processed) / sampling_rate
            out[i] = encoder.embed_utterance(processed)
            progress.advance(1)
    finally:
        torch.set_num_threads(threads)
    return out, speech
