# Stage rules: see workflow/rules/common.smk for input functions.
# Scene previews: a tonemapped PNG per scene, noisy (lowest spp) beside the reference.


rule preview:
    input:
        unpack(get_preview_inputs),
    output:
        f"{RESULTS}/previews/{{scene}}.png",
    log:
        f"{LOGS}/preview/{{scene}}.log",
    conda:
        "../../envs/evaluate.yaml"
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    params:
        exposure=scene_exposure,
    shell:
        "specdenoise preview --scene {wildcards.scene} --noisy {input.noisy} --reference {input.reference}"
        " --exposure {params.exposure} --out {output} > {log} 2>&1"
