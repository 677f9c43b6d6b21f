#!/usr/bin/env bash
# Make a run's TLS material for Zenoh's mutual TLS: a CA and one certificate per role, all signed
# by the CA. The common name is the role's identity (pdo-coordinator, pdo-learner, pdo-diversifier,
# pdo-archive, pdo-viewer): the router's generated ACL (pdo/wire/access.py) lets each do only its role's
# work, so give every host the certificate of its role only. The router's certificate (the
# coordinator's) also names ROUTER_HOST, its hostname or IP, which workers check.
#   deploy/make-certs.sh CERT_DIR ROUTER_HOST [DAYS]
# writes CERT_DIR/ca.pem, router.pem and {learner,diversifier,archive,viewer}.pem with their -key.pem
set -euo pipefail
dir=${1:?usage: make-certs.sh CERT_DIR ROUTER_HOST [DAYS]}
host=${2:?usage: make-certs.sh CERT_DIR ROUTER_HOST [DAYS]}
days=${3:-365}
mkdir -p "$dir"
cd "$dir"
umask 077  # private keys are never readable by others, not even for a moment
openssl req -x509 -newkey rsa:2048 -nodes -keyout ca-key.pem -out ca.pem -days "$days" -subj "/CN=pdo-ca" 2>/dev/null
if [[ $host =~ ^[0-9.]+$ ]]; then san="IP:$host"; else san="DNS:$host"; fi
for name in router learner diversifier archive viewer; do
  if [[ $name == router ]]; then cn=pdo-coordinator; alt=$san; else cn=pdo-$name; alt=DNS:pdo-$name; fi
  openssl req -newkey rsa:2048 -nodes -keyout "$name-key.pem" -out "$name.csr" -subj "/CN=$cn" 2>/dev/null
  openssl x509 -req -in "$name.csr" -CA ca.pem -CAkey ca-key.pem -CAcreateserial -out "$name.pem" -days "$days" \
    -extfile <(printf 'subjectAltName=%s\nextendedKeyUsage=serverAuth,clientAuth\n' "$alt") 2>/dev/null
  rm "$name.csr"
done
chmod 644 ./*.pem && chmod 600 ./*-key.pem
echo "wrote $(pwd)/{ca,router,learner,diversifier,archive,viewer}.pem and keys for router $host"
