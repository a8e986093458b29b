# PrefLab study server image (see docs/deployment.md).
#
# Stage 1 builds the front end with Node; stage 2 installs the Python package
# with the headless-rendering libraries and copies the built front end in.
# Nothing is rendered at build time: domain files and clips live in volumes
# (/data/domains, /data/clips) and are made on the running container.

FROM node:20-bookworm-slim AS frontend
WORKDIR /src/frontend
COPY frontend/package.json frontend/package-lock.json ./
RUN npm ci --no-audit --no-fund
COPY frontend/ ./
RUN npm run build

FROM python:3.11-slim-bookworm AS app
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MUJOCO_GL=egl \
    PYOPENGL_PLATFORM=egl
# EGL through Mesa's CPU renderer, for rendering robot clips without a GPU.
RUN apt-get update \
 && apt-get install -y --no-install-recommends libegl1 libegl-mesa0 libgl1-mesa-dri \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY pyproject.toml README.md alembic.ini ./
COPY requirements/ requirements/
COPY backend/ backend/
COPY robots/ robots/
COPY migrations/ migrations/
COPY study_protocols/ study_protocols/
# Editable, so the package finds migrations/ beside its sources in /app; the
# versions are the locked ones (requirements/constraints.txt, scripts/lock).
RUN pip install -c requirements/constraints.txt -e .
COPY --from=frontend /src/frontend/dist frontend/dist
RUN useradd --create-home --uid 10001 preflab \
 && mkdir -p /data/domains /data/clips \
 && chown -R preflab /data
USER preflab
ENV PREFLAB_DOMAINS_DIR=/data/domains \
    PREFLAB_CLIP_CACHE_DIR=/data/clips
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=5s --start-period=30s --retries=6 \
  CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health', timeout=4)"]
CMD ["sh", "-c", "preflab db upgrade && exec preflab serve --host 0.0.0.0 --port 8000 --workers ${PREFLAB_WORKERS:-2}"]
