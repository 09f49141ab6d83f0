"""The HTTP API and its event streams over TLS, and the Python client over
TLS, against a real semmapd with certificates made for the run
(tests/support/make_test_certs.sh). gRPC over TLS with the C++ client:
tests/integration/test_tls.cpp."""

from __future__ import annotations

import ssl
import subprocess
from pathlib import Path
from typing import Iterator

import pytest

import semmap
from http_support import Http
from support import ServerProcess, start_semmapd

MAKE_TEST_CERTS = Path(__file__).resolve().parents[1] / "support" / "make_test_certs.sh"


@pytest.fixture(scope="module")
def certs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    directory = tmp_path_factory.mktemp("certs")
    subprocess.run([str(MAKE_TEST_CERTS), str(directory)], check=True)
    return directory


def tls_server(binary: str, certs: Path, workdir: Path, mutual: bool) -> ServerProcess:
    args = [f"--tls.cert_file={certs / 'server.pem'}", f"--tls.key_file={certs / 'server.key'}"]
    if mutual:
        args.append(f"--tls.client_ca_file={certs / 'ca.pem'}")
    return start_semmapd(binary, workdir, args)


@pytest.fixture(scope="module")
def server(semmapd_binary: str, certs: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServerProcess]:
    process = tls_server(semmapd_binary, certs, tmp_path_factory.mktemp("tls"), mutual=False)
    yield process
    assert process.stop() == 0, process.log()


@pytest.fixture(scope="module")
def mutual_server(semmapd_binary: str, certs: Path,
                  tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServerProcess]:
    process = tls_server(semmapd_binary, certs, tmp_path_factory.mktemp("mtls"), mutual=True)
    yield process
    assert process.stop() == 0, process.log()


def trusting(certs: Path, ca: str = "ca.pem", client: str = "") -> ssl.SSLContext:
    context = ssl.create_default_context(cafile=str(certs / ca))
    if client:
        context.load_cert_chain(str(certs / f"{client}.pem"), str(certs / f"{client}.key"))
    return context


def test_https_answers_like_http_and_refuses_plaintext(server: ServerProcess, certs: Path) -> None:
    assert "dashboard: https://" in server.log()
    https = Http(server.http_address, trusting(certs))
    assert https.get_json("/healthz") == {"status": "SERVING"}
    assert [m["name"] for m in https.get_json("/v1/maps")["maps"]] == ["default"]
    dashboard = https.get("/")
    assert dashboard.status == 200 and dashboard.headers["content-type"].startswith("text/html")
    # Plain HTTP to the HTTPS port gets no HTTP answer.
    with pytest.raises((ConnectionError, OSError)):
        Http(server.http_address).get("/healthz")
    # A client that does not trust the server's CA refuses it.
    with pytest.raises(ssl.SSLCertVerificationError):
        Http(server.http_address, trusting(certs, "other-ca.pem")).get("/healthz")
    assert https.get_json("/healthz") == {"status": "SERVING"}


def test_event_streams_run_over_tls(server: ServerProcess, certs: Path) -> None:
    https = Http(server.http_address, trusting(certs))
    stream = https.events("/v1/maps/default/events")
    assert stream.status == 200
    assert stream.headers["content-type"] == "text/event-stream"
    https.request("POST", "/v1/maps", body={"name": "kitchen"})  # an event of another map: not on this stream
    stream.sock.close()
    assert "kitchen" in [m["name"] for m in https.get_json("/v1/maps")["maps"]]


def test_the_python_client_connects_over_tls(server: ServerProcess, certs: Path) -> None:
    ca = (certs / "ca.pem").read_bytes()
    with semmap.Client(server.address, root_certificates=ca, timeout_s=5) as client:
        assert "default" in [m.name for m in client.maps()]
    with semmap.Client(server.address, timeout_s=5) as plaintext:
        with pytest.raises(semmap.errors.Unavailable):
            plaintext.maps()
    with pytest.raises(ValueError, match="give both or neither"):
        semmap.Client(server.address, root_certificates=ca, private_key=b"key")


def test_mutual_tls_wants_a_client_certificate_from_the_client_ca(mutual_server: ServerProcess,
                                                                   certs: Path) -> None:
    assert "tls=mutual" in mutual_server.log()
    admitted = Http(mutual_server.http_address, trusting(certs, client="client"))
    assert admitted.get_json("/healthz") == {"status": "SERVING"}
    for client in ("", "other-client"):
        with pytest.raises((ssl.SSLError, ConnectionError, OSError)):
            Http(mutual_server.http_address, trusting(certs, client=client)).get("/healthz")
    ca = (certs / "ca.pem").read_bytes()
    with semmap.Client(mutual_server.address, root_certificates=ca,
                       certificate_chain=(certs / "client.pem").read_bytes(),
                       private_key=(certs / "client.key").read_bytes(), timeout_s=5) as client:
        assert [m.name for m in client.maps()] == ["default"]
    with semmap.Client(mutual_server.address, root_certificates=ca, timeout_s=5) as anonymous:
        with pytest.raises(semmap.errors.Unavailable):
            anonymous.maps()
