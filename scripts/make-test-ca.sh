#!/usr/bin/env bash
# Makes a throwaway certificate authority and certificates for trying gpmapd's TLS, with
# openssl: DIR/ca.pem (give it to clients: gpmapctl --tls-ca), DIR/server.pem + server.key
# (tls.cert_file, tls.key_file; valid for localhost, 127.0.0.1 and the names given), and
# DIR/client.pem + client.key (a client certificate for mutual TLS: tls.client_ca_file is then
# ca.pem, and clients pass --tls-cert/--tls-key). For tests and trials: a real deployment gets
# its certificates from its own CA.
# Usage: scripts/make-test-ca.sh DIR [SERVER_NAME ...]
set -euo pipefail
dir="${1:?usage: make-test-ca.sh DIR [SERVER_NAME ...]}"
shift
mkdir -p "$dir"
cd "$dir"
names="DNS:localhost,IP:127.0.0.1,IP:::1"
for name in "$@"; do names="$names,DNS:$name"; done
key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null; }
key ca.key
openssl req -x509 -new -key ca.key -out ca.pem -days 30 -subj "/CN=gpmap test CA" \
  -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign"
for who in server client; do
  key "$who.key"
  openssl req -new -key "$who.key" -out "$who.csr" -subj "/CN=gpmap $who"
  if [ "$who" = server ]; then
    printf 'subjectAltName=%s\nextendedKeyUsage=serverAuth\n' "$names" > "$who.ext"
  else
    printf 'extendedKeyUsage=clientAuth\n' > "$who.ext"
  fi
  openssl x509 -req -in "$who.csr" -CA ca.pem -CAkey ca.key -CAcreateserial -out "$who.pem" -days 30 \
    -extfile "$who.ext" 2>/dev/null
  rm -f "$who.csr" "$who.ext"
done
chmod 600 ./*.key
echo "wrote $dir/ca.pem, server.pem, server.key, client.pem, client.key"
