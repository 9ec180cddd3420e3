# specdenoise: spectral render denoising (SRd chroma + OIDN luminance, composed in YUV).
# Stages live in workflow/rules/, one file each; the Python that does the work is
# the specdenoise package (src/specdenoise), called through its CLI.
from snakemake.utils import min_version

min_version("9.0")

# Without this, every job event starts a chain of 1-s scheduler passes that never ends;
# late in the default run they took a third of a core from the trainings (the module
# says how, docs/decisions.md how much).
from specdenoise.snakemake_scheduler import coalesce_reevaluation_timers

coalesce_reevaluation_timers()


# The default config, unless --configfile names another: Snakemake would otherwise
# merge the two, and a smoke run would inherit every scene of the default run.
if not workflow.overwrite_configfiles:

    configfile: "config/config.yaml"


report: "workflow/report/workflow.rst"


include: "workflow/rules/common.smk"
include: "workflow/rules/render.smk"
include: "workflow/rules/split.smk"
include: "workflow/rules/train.smk"
include: "workflow/rules/denoise.smk"
include: "workflow/rules/evaluate.smk"
include: "workflow/rules/preview.smk"


rule all:
    default_target: True
    input:
        get_final_output(),
