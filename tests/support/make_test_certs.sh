#!/usr/bin/env bash
# Writes throw-away TLS certificates for the TLS tests into DIR (made fresh on
# every run, valid for 2 days, P-256 keys):
#   ca.pem/ca.key            the CA that signs the server's and the client's certificate
#   server.pem/server.key    the server, for 127.0.0.1, ::1 and localhost
#   client.pem/client.key    a client, for mutual TLS
#   other-ca.pem             an unrelated CA (a client trusting it must refuse the server)
#   other-client.pem/.key    a client signed by the unrelated CA (a server requiring ca.pem must refuse it)
#   other.key                a key that belongs to none of the certificates
set -euo pipefail
dir=${1:?usage: make_test_certs.sh DIR}
mkdir -p "$dir"
cd "$dir"
key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null; }
ca() { key "$1.key"; openssl req -x509 -new -key "$1.key" -out "$1.pem" -days 2 -subj "/CN=semmap test $1" 2>/dev/null; }
signed() {  # NAME CA EXTENSIONS
  key "$1.key"
  openssl req -new -key "$1.key" -out "$1.csr" -subj "/CN=semmap test $1" 2>/dev/null
  printf '%s\n' "$3" >"$1.ext"
  openssl x509 -req -in "$1.csr" -CA "$2.pem" -CAkey "$2.key" -CAcreateserial -out "$1.pem" -days 2 \
    -extfile "$1.ext" 2>/dev/null
  rm -f "$1.csr" "$1.ext"
}
ca ca
ca other-ca
signed server ca "subjectAltName=IP:127.0.0.1,IP:::1,DNS:localhost
extendedKeyUsage=serverAuth"
signed client ca "extendedKeyUsage=clientAuth"
signed other-client other-ca "extendedKeyUsage=clientAuth"
key other.key
