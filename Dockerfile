# mvdesc service, CPU. Build from the repository root:
#   docker build -t mvdesc:cpu .
#   docker run --rm -p 8000:8000 mvdesc:cpu
# With podman: the docker image format (its default OCI format drops HEALTHCHECK), then the
# untagged build stage removed by its label:
#   podman build --format docker -t mvdesc:cpu . && podman image prune -f --filter label=mvdesc.stage=build
# The image carries the mvdesc package, so it serves the bundled default checkpoint
# (model/mvdesc/weights/default.safetensors) when the tree has one. Another checkpoint:
#   docker run --rm -p 8000:8000 -v $PWD/ckpt.safetensors:/models/mvdesc.safetensors:ro \
#       -e MVDESC_CHECKPOINT=/models/mvdesc.safetensors mvdesc:cpu
# BASE_IMAGE: any Debian-like image with python3 (>= 3.10) and python3-venv. SYSTEM_PACKAGES are
# installed with apt-get only when the base lacks them. Wheels in deploy/wheelhouse/ make the
# build offline (tests/deploy/test_image.py builds it so, with podman and --network none).
ARG BASE_IMAGE=python:3.11-slim

FROM ${BASE_IMAGE} AS build
# only on this stage's image (the runtime stage starts from the base again): what to prune after a build
LABEL mvdesc.stage=build
ARG TORCH_INDEX=https://download.pytorch.org/whl/cpu
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
RUN python3 -m venv /opt/venv
WORKDIR /src
COPY deploy/wheelhouse/ /wheelhouse/
# setup.py: the compiled kernels, built where the base has a C compiler (python:3.11-slim has none:
# the image then runs numba's twins of them, the same bits)
COPY pyproject.toml setup.py README.md ./
COPY model ./model
COPY service ./service
COPY client ./client
# CPU build of torch first, so resolving mvdesc does not pull a CUDA build
RUN if ls /wheelhouse/*.whl >/dev/null 2>&1; then \
        /opt/venv/bin/pip install --no-index --find-links /wheelhouse torch==2.13.0 \
        && /opt/venv/bin/pip install --no-index --find-links /wheelhouse ".[service]"; \
    else \
        /opt/venv/bin/pip install --index-url ${TORCH_INDEX} torch==2.13.0 \
        && /opt/venv/bin/pip install ".[service]"; \
    fi

FROM ${BASE_IMAGE}
# Open3D's runtime libraries (it links GL/EGL/X11 even when nothing is drawn) and libusb
ARG SYSTEM_PACKAGES="libgl1 libegl1 libgomp1 libusb-1.0-0"
RUN if ! dpkg -s ${SYSTEM_PACKAGES} >/dev/null 2>&1; then \
        apt-get update \
        && apt-get install -y --no-install-recommends ${SYSTEM_PACKAGES} \
        && rm -rf /var/lib/apt/lists/*; \
    fi
RUN useradd --create-home --uid 10001 mvdesc
COPY --from=build /opt/venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    NUMBA_CACHE_DIR=/opt/mvdesc-cache/numba \
    MVDESC_CACHE_DIR=/opt/mvdesc-cache \
    MVDESC_HOST=0.0.0.0 \
    MVDESC_PORT=8000 \
    MVDESC_DEVICE=cpu
# Ready means fast: the image ships the compiled rendering kernels and the bundled checkpoint's
# exported network (the service also warms up before /readyz; a CPU unlike the build machine's
# recompiles the kernels once, into the same writable cache).
RUN mkdir -p /opt/mvdesc-cache \
    && python -c "from mvdesc.checkpoint import default_checkpoint, load_model; from mvdesc.inference import warm_up; \
p = default_checkpoint(); print('warm-up:', round(warm_up(load_model(p)), 1), 's') if p else print('no bundled checkpoint')" \
    && chown -R 10001 /opt/mvdesc-cache
USER 10001
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=120s --retries=3 \
    CMD python -c "import urllib.request,sys; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4).status == 200 else 1)"
CMD ["mvdesc", "serve"]
