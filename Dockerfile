# The Meta-Controller server: REST on 8000, gRPC on 50051, registry + adapters in the /data volume.
#   docker build -t metacontroller .
#   docker run -p 8000:8000 -p 50051:50051 -v metacontroller-data:/data metacontroller
# Settings: any METACONTROLLER_* variable (e.g. -e METACONTROLLER_API_KEYS='["k1"]'), see service/settings.py.
FROM python:3.11-slim

# MUJOCO_GL=disable: the server never renders, the image has no OpenGL libraries, dm_control must not look.
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MUJOCO_GL=disable

RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin metacontroller \
    && mkdir /data && chown metacontroller:metacontroller /data
WORKDIR /app

# CPU-only torch from PyTorch's index (PyPI's wheel bundles CUDA); 2.13.0+cpu satisfies the pin in
# constraints.txt, and PyPI stays reachable for torch's own pinned dependencies.
COPY constraints.txt ./
RUN pip install -c constraints.txt torch==2.13.0 \
        --index-url https://download.pytorch.org/whl/cpu --extra-index-url https://pypi.org/simple

# The other dependencies, read from the two pyproject files, in a layer that code edits do not invalidate.
COPY pyproject.toml ./
COPY clients/python/pyproject.toml clients/python/
RUN python -c "import tomllib; print('\n'.join(d for f in ('pyproject.toml', 'clients/python/pyproject.toml') \
        for d in tomllib.load(open(f, 'rb'))['project']['dependencies']))" > /tmp/requirements.txt \
    && pip install -c constraints.txt -r /tmp/requirements.txt && rm /tmp/requirements.txt

# Code, the committed datasets (demos, splits) and model/weights. Editable, as in the README: the datasets
# and the shipped backbone are found next to the code.
COPY . .
RUN pip install -c constraints.txt -e clients/python -e .

USER metacontroller
VOLUME /data
EXPOSE 8000 50051
HEALTHCHECK --interval=30s --timeout=5s --start-period=60s --retries=3 \
    CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4)"
CMD ["metacontroller", "serve", "--host", "0.0.0.0", "--http-port", "8000", "--grpc-port", "50051", \
     "--data-dir", "/data"]
