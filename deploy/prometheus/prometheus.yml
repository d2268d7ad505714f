# Prometheus scraping granqd's /metrics (granqd --http [HOST:]PORT; text format 0.0.4).
#
# Without --tokens (granqd then serves loopback only) /metrics needs no credentials: run
# Prometheus on the node itself and delete the `authorization` block.
# With --tokens, /metrics is for admins only. Make a token for Prometheus and put it, alone on
# one line, in a file only Prometheus can read:
#   granqd add-token prometheus --admin --tokens /etc/granq/tokens > /etc/prometheus/granq.token
#   chown prometheus: /etc/prometheus/granq.token && chmod 0400 /etc/prometheus/granq.token
#   systemctl reload granqd        # granqd re-reads the tokens on SIGHUP
# granqd's HTTP side is plain HTTP: a token sent to a non-loopback address travels in clear, so
# scrape over loopback (Prometheus on the node), an SSH tunnel or a TLS-terminating proxy.
#
# Check with: promtool check config deploy/prometheus/prometheus.yml
global:
  scrape_interval: 15s
  evaluation_interval: 15s

scrape_configs:
  - job_name: granqd
    metrics_path: /metrics
    scheme: http
    scrape_interval: 10s
    authorization:
      type: Bearer
      credentials_file: /etc/prometheus/granq.token
    static_configs:
      - targets: ["127.0.0.1:8080"]   # granqd --http 127.0.0.1:8080
        labels:
          node: compute-01
