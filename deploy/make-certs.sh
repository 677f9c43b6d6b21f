#!/usr/bin/env bash
# Make a run's TLS material: a CA, the router's certificate (for its hostname or IP) and one
# worker certificate, all signed by the CA, for Zenoh's mutual TLS.
#   deploy/make-certs.sh CERT_DIR ROUTER_HOST [DAYS]
set -euo pipefail
dir=${1:?usage: make-certs.sh CERT_DIR ROUTER_HOST [DAYS]}
host=${2:?usage: make-certs.sh CERT_DIR ROUTER_HOST [DAYS]}
days=${3:-365}
mkdir -p "$dir"
cd "$dir"
openssl req -x509 -newkey rsa:2048 -nodes -keyout ca-key.pem -out ca.pem -days "$days" -subj "/CN=pdo-ca" 2>/dev/null
if [[ $host =~ ^[0-9.]+$ ]]; then san="IP:$host"; else san="DNS:$host"; fi
for name in router worker; do
  subject=$([[ $name == router ]] && echo "$host" || echo "pdo-worker")
  openssl req -newkey rsa:2048 -nodes -keyout "$name-key.pem" -out "$name.csr" -subj "/CN=$subject" 2>/dev/null
  ext=$([[ $name == router ]] && echo "subjectAltName=$san" || echo "subjectAltName=DNS:pdo-worker")
  openssl x509 -req -in "$name.csr" -CA ca.pem -CAkey ca-key.pem -CAcreateserial -out "$name.pem" -days "$days" \
    -extfile <(printf '%s\nextendedKeyUsage=serverAuth,clientAuth\n' "$ext") 2>/dev/null
  rm "$name.csr"
done
chmod 600 ./*-key.pem
echo "wrote $(pwd)/{ca,router,worker}.pem and keys for router $host"
