# nginx from Debian 12 with the repository's docker/nginx.conf (the file tests/clients/nginx_test.py runs).
FROM debian:12-slim
RUN apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends nginx curl \
    && rm -rf /var/lib/apt/lists/* \
    && mkdir -p /tmp/nginx-body /tmp/nginx-proxy && chown www-data:www-data /tmp/nginx-body /tmp/nginx-proxy
COPY docker/nginx.conf /etc/nginx/nginx.conf
RUN sed -i '1i user www-data;' /etc/nginx/nginx.conf && nginx -t
EXPOSE 8080 8443
CMD ["nginx", "-g", "daemon off;"]
HEALTHCHECK --interval=15s --timeout=3s CMD curl -fsS http://127.0.0.1:8080/healthz || exit 1
