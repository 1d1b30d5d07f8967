"""Several nodes on loopback for the multi-node proofs (tests/app/test_cluster.py, benchmarks/distributed.py):
``planetscope serve`` and ``planetscope worker`` processes with PLANETSCOPE_QUEUE=procrastinate, one shared
PostgreSQL database and one S3 bucket (moto's server), each node with its own empty data directory so that
any remaining local-disk coupling fails.

Every process runs in its own session (its pool workers share its group), so a test can SIGKILL, SIGSTOP or
SIGCONT a whole node; :meth:`Cluster.close` kills whatever is left, even after a failure.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import httpx

from tests.support.crash import server_env
from tests.support.process import Server, Worker, read_log


class Cluster:
    """API nodes and worker nodes on one database and one bucket."""

    def __init__(
        self,
        root: Path,
        database_url: str,
        blob_url: str,
        s3_env: dict[str, str],
        *,
        lease_s: float = 6.0,
        pool_workers: int = 1,
        sync_budget_s: float = 20.0,
    ):
        self.root = Path(root)
        self.database_url = database_url
        self.blob_url = blob_url
        self.s3_env = s3_env
        self.lease_s = lease_s
        self.pool_workers = pool_workers
        self.sync_budget_s = sync_budget_s
        self.servers: dict[str, Server] = {}
        self.workers: dict[str, Worker] = {}
        self.client = httpx.Client(timeout=60)

    def env(self, name: str) -> dict[str, str]:
        data = self.root / name / "data"
        data.mkdir(parents=True, exist_ok=True)
        env = server_env(data, workers=self.pool_workers, sync_budget_s=self.sync_budget_s)
        env.update(self.s3_env)
        env.update(
            {
                "PLANETSCOPE_DATABASE_URL": self.database_url,
                "PLANETSCOPE_QUEUE": "procrastinate",
                "PLANETSCOPE_BLOB_URL": self.blob_url,
                "PLANETSCOPE_NODE_ID": name,
                "PLANETSCOPE_LEASE_S": str(self.lease_s),
                "PLANETSCOPE_RESERVED_DIAGNOSIS_WORKERS": "0",
            }
        )
        return env

    def start_server(self, name: str) -> Server:
        server = Server(self.env(name), self.root / f"{name}.log")
        self.servers[name] = server
        return server

    def start_worker(self, name: str) -> Worker:
        worker = Worker(name, self.env(name), self.root / f"{name}.log")
        self.workers[name] = worker
        return worker

    def wait_ready(self, timeout_s: float = 120.0) -> None:
        """Every API node answers /readyz 200 and every worker process logged "worker started" (app/jobs/worker.py
        says when) — the current process of each: a restarted node appends to its earlier process's log."""
        for server in self.servers.values():
            server.wait_ready(self.client, timeout_s)
        deadline = time.monotonic() + timeout_s
        for worker in self.workers.values():
            while '"message": "worker started"' not in worker.log():
                if not worker.alive():
                    raise AssertionError(f"worker {worker.name} exited:\n{worker.log()}")
                if time.monotonic() > deadline:
                    raise AssertionError(f"worker {worker.name} did not start:\n{worker.log()}")
                time.sleep(0.2)

    def url(self, name: str) -> str:
        return self.servers[name].base_url

    def job(self, node: str, job_id: str) -> dict[str, Any]:
        return self.client.get(f"{self.url(node)}/v1/jobs/{job_id}").json()

    def wait_job(self, node: str, job_id: str, timeout_s: float = 120.0) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        while True:
            job = self.job(node, job_id)
            if job["status"] in ("done", "failed", "cancelled") or time.monotonic() > deadline:
                return job
            time.sleep(0.1)

    def logs(self, limit: int = 6000) -> str:
        """The end of every node's log file (a restarted node's earlier processes included)."""
        nodes = [*self.servers.items(), *self.workers.items()]
        return "\n".join(f"--- {name} ({node.log_path})\n{read_log(node.log_path, 0, limit)}" for name, node in nodes)

    def close(self) -> None:
        for worker in self.workers.values():
            worker.close()
        for server in self.servers.values():
            server.close()
        self.client.close()
