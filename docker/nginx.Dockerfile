# nginx from Debian 12 with the repository's docker/nginx.conf (the file tests/clients/nginx_test.py runs).
ARG BASE_IMAGE=debian:12
FROM ${BASE_IMAGE}
RUN apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends nginx curl \
    && rm -rf /var/lib/apt/lists/* \
    && mkdir -p /tmp/nginx-body /tmp/nginx-proxy && chown www-data:www-data /tmp/nginx-body /tmp/nginx-proxy
COPY docker/nginx.conf /etc/nginx/nginx.conf
# nginx -t resolves the upstream's name, which exists only on compose's network: check a
# copy that points it at 127.0.0.1.
RUN sed -i '1i user www-data;' /etc/nginx/nginx.conf \
    && sed 's/server procbaked:8080;/server 127.0.0.1:8080;/' /etc/nginx/nginx.conf > /tmp/check.conf \
    && nginx -t -c /tmp/check.conf && rm /tmp/check.conf
EXPOSE 8080 8443
CMD ["nginx", "-g", "daemon off;"]
HEALTHCHECK --interval=15s --timeout=3s CMD curl -fsS http://127.0.0.1:8080/healthz || exit 1
