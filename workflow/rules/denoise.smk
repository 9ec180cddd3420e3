# Stage rules: see workflow/rules/common.smk for input functions.
# OIDN (luminance) and SRd (chroma) on the noisy color of each test view, both through
# `specdenoise denoise`, then the YUV composition: Y from oidn.exr, U,V from srd.exr.


rule denoise_oidn:
    input:
        unpack(get_oidn_inputs),
    output:
        exr=denoised(method="oidn"),
        timing=f"{TIMINGS}/denoise_oidn/{{scene}}/{{view}}.json",
    log:
        f"{LOGS}/denoise_oidn/{{scene}}/{{view}}.log",
    benchmark:
        f"{BENCHMARKS}/denoise_oidn/{{scene}}/{{view}}.tsv"
    conda:
        "../../envs/denoise.yaml"
    threads: config["denoise"]["oidn_threads"]
    resources:
        mem_mb=2000,
        runtime=10,
    params:
        aux=oidn_aux_option,
        quality=config["denoise"]["oidn_quality"],
    shell:
        "specdenoise denoise --method oidn --color {input.noisy} {params.aux}"
        " --quality {params.quality} --threads {threads} --out {output.exr}"
        " --timing {output.timing} > {log} 2>&1"


rule denoise_srd:
    input:
        unpack(get_srd_denoise_inputs),
    output:
        exr=denoised(method="{model}"),
        timing=f"{TIMINGS}/denoise_srd/{{scene}}/{{view}}/{{model}}.json",
    log:
        f"{LOGS}/denoise_srd/{{scene}}/{{view}}/{{model}}.log",
    benchmark:
        f"{BENCHMARKS}/denoise_srd/{{scene}}/{{view}}/{{model}}.tsv"
    conda:
        "../../envs/train.yaml"
    threads: config["train"]["infer_threads"]
    resources:
        mem_mb=4000,
        runtime=10,
    params:
        tile=config["train"]["tile"],
        overlap=config["train"]["tile_overlap"],
        inputs=srd_input_options,
    shell:
        "specdenoise denoise --method srd --model {input.model} --color {input.noisy} {params.inputs}"
        " --out {output.exr} --timing {output.timing} --threads {threads}"
        " --tile {params.tile} --overlap {params.overlap}"
        " > {log} 2>&1"


rule compose:
    input:
        srd=denoised(method="srd"),
        oidn=denoised(method="oidn"),
    output:
        exr=denoised(method="final"),
        timing=f"{TIMINGS}/compose/{{scene}}/{{view}}.json",
    log:
        f"{LOGS}/compose/{{scene}}/{{view}}.log",
    benchmark:
        f"{BENCHMARKS}/compose/{{scene}}/{{view}}.tsv"
    conda:
        "../../envs/denoise.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    params:
        domain=config["denoise"]["compose_domain"],
        exposure=scene_exposure,
    shell:
        "specdenoise compose --srd {input.srd} --oidn {input.oidn} --domain {params.domain}"
        " --exposure {params.exposure} --out {output.exr} --timing {output.timing} > {log} 2>&1"


# Final of the poster's SRd design, for the tables.
use rule compose as compose_poster with:
    input:
        srd=denoised(method="srd_poster"),
        oidn=denoised(method="oidn"),
    output:
        exr=denoised(method="final_poster"),
        timing=f"{TIMINGS}/compose_poster/{{scene}}/{{view}}.json",
    log:
        f"{LOGS}/compose_poster/{{scene}}/{{view}}.log",
    benchmark:
        f"{BENCHMARKS}/compose_poster/{{scene}}/{{view}}.tsv"
