# Textured renders, which no default scene has: 12 views of the procedural `textured`
# family as evaluation-only test views (input rung only, no convergence ladder), added
# to the default run's tables. Nothing is trained on them; the default run's models are
# reused. docs/decisions.md, "Chroma transfer: albedo demodulated", and README.
#   .venv/bin/snakemake --profile workflow/profiles/default --cores 2 \
#       --configfile config/config.yaml config/textured.yaml
scenes:
  textured:
    views: {count: 12}
    usage: evaluation
    convergence: false
