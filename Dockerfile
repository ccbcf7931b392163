# mvdesc service, CPU. Build from the repository root:
#   mvdesc import-weights ../shared/weights/mvdesc-3dmatch deploy/models/mvdesc.safetensors
#   docker build -t mvdesc:cpu .
#   docker run --rm -p 8000:8000 mvdesc:cpu
# Without a bundled checkpoint, mount one: -v /path/to/ckpt.safetensors:/models/mvdesc.safetensors:ro
FROM python:3.11-slim AS build
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
RUN python -m venv /opt/venv
# CPU build of torch first, so resolving mvdesc does not pull a CUDA build
RUN /opt/venv/bin/pip install --index-url https://download.pytorch.org/whl/cpu torch==2.13.0
WORKDIR /src
COPY pyproject.toml README.md ./
COPY model ./model
COPY service ./service
COPY client ./client
RUN /opt/venv/bin/pip install ".[service]"

FROM python:3.11-slim
# Open3D's runtime libraries (it links GL/EGL/X11 even when nothing is drawn) and libusb
RUN apt-get update \
    && apt-get install -y --no-install-recommends libgl1 libegl1 libgomp1 libusb-1.0-0 \
    && rm -rf /var/lib/apt/lists/*
RUN useradd --create-home --uid 10001 mvdesc
COPY --from=build /opt/venv /opt/venv
COPY deploy/models/ /models/
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    NUMBA_CACHE_DIR=/tmp/numba-cache \
    MVDESC_CHECKPOINT=/models/mvdesc.safetensors \
    MVDESC_HOST=0.0.0.0 \
    MVDESC_PORT=8000 \
    MVDESC_DEVICE=cpu
USER 10001
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=120s --retries=3 \
    CMD python -c "import urllib.request,sys; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4).status == 200 else 1)"
CMD ["mvdesc", "serve"]
