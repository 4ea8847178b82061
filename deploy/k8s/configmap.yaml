# The run: every coordinator flag is a TOML key. The output folder, listen address and local
# workers are set by the StatefulSet's arguments.
apiVersion: v1
kind: ConfigMap
metadata:
  name: precog-run
  labels:
    app.kubernetes.io/name: precog
data:
  run.toml: |
    trials = 30
    method = "both"
    generations = 50
    population = 25
    seed = 0
    preset = "paper"
    regression = "fast"
    steps = 10000
