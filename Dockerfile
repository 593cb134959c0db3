# CPU image of act2comm for checkpoint evaluation and the theory CLI.
#   docker build -t act2comm .
#   docker run --rm -v "$PWD/checkpoints:/ckpt" act2comm act2comm-evaluate ckpt_path=/ckpt/...
#   docker run --rm act2comm act2comm capacity --env erratic_robot --curve 20
# The base is pinned by version; pin it by digest too where your registry allows.
FROM python:3.11.7-slim-bookworm

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MPLBACKEND=Agg

RUN useradd --create-home --uid 1000 act2comm
WORKDIR /app

# Dependencies first, in their own layer: torch's CPU build, then the package's own
# requirements, resolved from pyproject.toml against an empty package.
ARG TORCH_SPEC=torch==2.13.0
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
# hadolint ignore=DL3013
RUN pip install --index-url "${TORCH_INDEX_URL}" "${TORCH_SPEC}"
COPY pyproject.toml README.md ./
RUN mkdir act2comm && touch act2comm/__init__.py \
    && pip install . \
    && pip uninstall --yes act2comm \
    && rm -rf act2comm build

# The code, its Hydra configs inside (act2comm/conf): act2comm-train and act2comm-evaluate run
# from any folder. No training artefacts, checkpoints or results are baked in (.dockerignore).
COPY act2comm ./act2comm
RUN pip install --no-deps . && rm -rf act2comm build && mkdir outputs && chown 1000 outputs

USER 1000
CMD ["act2comm", "--help"]
