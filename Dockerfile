# One image for the service and the sim worker (they differ only in their command).
FROM python:3.11-slim-bookworm
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 MUJOCO_GL=egl
# EGL through Mesa's llvmpipe: MuJoCo renders headless on the CPU.
RUN apt-get update \
 && apt-get install -y --no-install-recommends libegl1 libgl1 libgles2 libglib2.0-0 curl \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /app
# uv.lock's versions (the Makefile's uv), the postgres extra, into a venv on PATH.
ENV UV_PROJECT_ENVIRONMENT=/opt/atg UV_PYTHON_DOWNLOADS=never UV_COMPILE_BYTECODE=1 PATH=/opt/atg/bin:$PATH
RUN pip install --no-cache-dir uv==0.13.15
COPY pyproject.toml uv.lock README.md LICENSE ./
COPY planner planner
COPY db db
COPY service service
COPY sim_worker sim_worker
COPY benchmarks benchmarks
RUN uv sync --frozen --no-editable --no-cache --extra postgres
RUN useradd --create-home atg && mkdir -p /data && chown atg /data
USER atg
EXPOSE 8000
CMD ["atg-service", "serve", "--host", "0.0.0.0", "--port", "8000"]
