# planetscope: condition monitoring of planetary gearboxes, as a REST service.
# Binding 0.0.0.0 needs API keys: mount a keys file and set PLANETSCOPE_API_KEYS_FILE
# (planetscope keys create ...); without it the service refuses to start on a
# non-loopback address.
FROM python:3.11-slim
ENV PYTHONDONTWRITEBYTECODE=1 PIP_NO_CACHE_DIR=1 \
    NUMBA_CACHE_DIR=/var/cache/planetscope/numba PLANETSCOPE_DATA_DIR=/data
WORKDIR /opt/planetscope
COPY pyproject.toml README.md LICENSE ./
COPY model ./model
COPY app ./app
# EXTRAS=distributed adds procrastinate and boto3 for several nodes (docker-compose.yml); EXTRAS=opcua the OPC UA
# server (EXPOSE 4840 with PLANETSCOPE_OPCUA_URL=opc.tcp://0.0.0.0:4840/planetscope)
ARG EXTRAS=""
RUN pip install ".${EXTRAS:+[$EXTRAS]}" && useradd --system --home /data planetscope \
    && mkdir -p /data "$NUMBA_CACHE_DIR" && chown planetscope /data "$NUMBA_CACHE_DIR"
USER planetscope
# compile the kernel once at build time so a container start does not pay for it
RUN planetscope simulate --degree-percent 0 --duration-s 0.5 --out /tmp/warm.npy
VOLUME /data
EXPOSE 8000
STOPSIGNAL SIGTERM
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s \
    CMD python -c "import urllib.request,sys; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/healthz').status != 200)"
ENTRYPOINT ["planetscope"]
CMD ["serve", "--host", "0.0.0.0", "--port", "8000"]
