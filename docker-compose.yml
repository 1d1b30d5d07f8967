# planetscope on several nodes (README, "Several nodes"): PostgreSQL, an S3-compatible store (MinIO), two API
# nodes behind no balancer of their own (ports 8001 and 8002) and three workers, each with an empty local
# data directory. `docker compose up --build`; the first start prints the operator's API key once in the log
# of the `keys` service (`docker compose logs keys`).
x-planetscope: &planetscope
  build:
    context: .
    args:
      EXTRAS: distributed
  environment: &env
    PLANETSCOPE_QUEUE: procrastinate
    PLANETSCOPE_DATABASE_URL: postgresql+psycopg://planetscope:planetscope@postgres:5432/planetscope
    PLANETSCOPE_BLOB_URL: s3://planetscope/fleet
    PLANETSCOPE_S3_ENDPOINT_URL: http://minio:9000
    AWS_ACCESS_KEY_ID: planetscope
    AWS_SECRET_ACCESS_KEY: planetscope-secret
    AWS_DEFAULT_REGION: us-east-1
    PLANETSCOPE_API_KEYS_FILE: /keys/keys.json
    PLANETSCOPE_WORKERS: "2"
  volumes:
    - keys:/keys
  # a worker exits 1 when it cannot go on (its database gone for a moment, say) and 0 when stopped
  restart: on-failure
  depends_on:
    postgres: {condition: service_healthy}
    bucket: {condition: service_completed_successfully}
    keys: {condition: service_completed_successfully}

services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: planetscope
      POSTGRES_PASSWORD: planetscope
      POSTGRES_DB: planetscope
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "planetscope"]
      interval: 2s
      retries: 30

  minio:
    image: minio/minio
    command: server /data
    environment:
      MINIO_ROOT_USER: planetscope
      MINIO_ROOT_PASSWORD: planetscope-secret
    volumes:
      - blobs:/data

  bucket:  # makes the bucket once, then exits
    image: minio/mc
    depends_on: [minio]
    entrypoint: ["sh", "-c", "until mc alias set s3 http://minio:9000 planetscope planetscope-secret; do sleep 1; done; mc mb --ignore-existing s3/planetscope"]

  keys:  # the operator's key, made once (printed in this service's log)
    build:
      context: .
      args:
        EXTRAS: distributed
    user: root
    environment:
      PLANETSCOPE_API_KEYS_FILE: /keys/keys.json
    volumes:
      - keys:/keys
    entrypoint: ["sh", "-c", "test -f /keys/keys.json || planetscope keys create --name operator --scopes ingest,read,simulate,admin --assets '*'; chmod 0644 /keys/keys.json"]

  api-1:
    <<: *planetscope
    command: ["serve", "--host", "0.0.0.0", "--port", "8000"]
    environment: {<<: *env, PLANETSCOPE_NODE_ID: api-1}
    ports: ["8001:8000"]

  api-2:
    <<: *planetscope
    command: ["serve", "--host", "0.0.0.0", "--port", "8000"]
    environment: {<<: *env, PLANETSCOPE_NODE_ID: api-2}
    ports: ["8002:8000"]

  worker-1:
    <<: *planetscope
    command: ["worker"]
    environment: {<<: *env, PLANETSCOPE_NODE_ID: worker-1}
    healthcheck: {disable: true}

  worker-2:
    <<: *planetscope
    command: ["worker"]
    environment: {<<: *env, PLANETSCOPE_NODE_ID: worker-2}
    healthcheck: {disable: true}

  worker-3:
    <<: *planetscope
    command: ["worker"]
    environment: {<<: *env, PLANETSCOPE_NODE_ID: worker-3}
    healthcheck: {disable: true}

volumes:
  pgdata:
  blobs:
  keys:
