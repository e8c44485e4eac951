# The project's set-up in a container: the same ./dev setup a fresh machine runs, nothing else.
# Keep this file in step with tools/setup.sh (it only installs what that script expects to find:
# Python 3.11, cmake, g++, flock). Build from the repository root:
#   docker build -f docker/Dockerfile -t af-mirror .
#   docker run --rm af-mirror            # the main job (./dev demo)
#   docker run --rm af-mirror ./dev test # the test suite
# torch==2.13.0 is pinned; pass a directory holding its CPU wheel with --build-arg PIP_FIND_LINKS=/wheels
# (and COPY it in) to avoid the much larger default build.
FROM python:3.11-slim-bookworm

RUN apt-get update \
 && apt-get install -y --no-install-recommends cmake g++ make util-linux git \
 && rm -rf /var/lib/apt/lists/*

ARG PIP_FIND_LINKS=
ENV PIP_FIND_LINKS=${PIP_FIND_LINKS}

WORKDIR /af
COPY . /af
RUN ./dev setup

CMD ["./dev", "demo"]
