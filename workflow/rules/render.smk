# Spectral rendering with Mitsuba 3: noisy ladder, references, aux features.


rule render_noisy:
    output:
        noisy(),
    log:
        f"{LOGS}/render_noisy/{{scene}}/{{view}}/{{spp}}.log",
    benchmark:
        f"{BENCHMARKS}/render_noisy/{{scene}}/{{view}}/{{spp}}.tsv"
    conda:
        "../../envs/render.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=noisy_runtime,
    params:
        camera=camera_json,
        seed=noisy_seed,
        variation=scene_variation,
        width=config["image"]["width"],
        height=config["image"]["height"],
    shell:
        "specdenoise render --role noisy --scene {wildcards.scene} --camera '{params.camera}'"
        " --width {params.width} --height {params.height} --spp {wildcards.spp}"
        " --seed {params.seed} {params.variation} --threads {threads} --out {output} > {log} 2>&1"


# Extra independent realizations of a training view: the same render, another seed.
use rule render_noisy as render_noisy_realization with:
    output:
        noisy(realization="{k}"),
    log:
        f"{LOGS}/render_noisy_realization/{{scene}}/{{view}}/{{spp}}_r{{k}}.log",
    benchmark:
        f"{BENCHMARKS}/render_noisy_realization/{{scene}}/{{view}}/{{spp}}_r{{k}}.tsv"


# Each reference is the mean of two independent halves (reference_spp/2 each): their
# difference measures the reference's own noise on every view, and metrics can
# remove it (dual-reference estimates, specdenoise.metrics).
rule render_reference:
    output:
        reference(half="{half}"),
    log:
        f"{LOGS}/render_reference/{{scene}}/{{view}}/{{half}}.log",
    benchmark:
        f"{BENCHMARKS}/render_reference/{{scene}}/{{view}}/{{half}}.tsv"
    conda:
        "../../envs/render.yaml"
    threads: config["render"]["reference_threads"]
    resources:
        mem_mb=2000,
        runtime=reference_runtime,
    params:
        camera=camera_json,
        seed=reference_seed,
        variation=scene_variation,
        spp=reference_half_spp,
        sampler=config["render"]["reference_sampler"],
        width=config["image"]["width"],
        height=config["image"]["height"],
    shell:
        "specdenoise render --role reference_{wildcards.half} --scene {wildcards.scene}"
        " --camera '{params.camera}' --width {params.width} --height {params.height}"
        " --spp {params.spp} --sampler {params.sampler} --seed {params.seed} {params.variation}"
        " --threads {threads} --out {output} > {log} 2>&1"


rule reference_mean:
    input:
        a=reference(half="a"),
        b=reference(half="b"),
    output:
        reference(),
    log:
        f"{LOGS}/reference_mean/{{scene}}/{{view}}.log",
    conda:
        "../../envs/render.yaml"
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    shell:
        "specdenoise reference-mean --halves {input.a} {input.b} --out {output} > {log} 2>&1"


rule render_aux:
    output:
        aux(),
    log:
        f"{LOGS}/render_aux/{{scene}}/{{view}}.log",
    benchmark:
        f"{BENCHMARKS}/render_aux/{{scene}}/{{view}}.tsv"
    conda:
        "../../envs/render.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        camera=camera_json,
        seed=aux_seed,
        variation=scene_variation,
        spp=config["render"]["aux_spp"],
        width=config["image"]["width"],
        height=config["image"]["height"],
    shell:
        "specdenoise render --role aux --scene {wildcards.scene} --camera '{params.camera}'"
        " --width {params.width} --height {params.height} --spp {params.spp}"
        " --seed {params.seed} {params.variation} --threads {threads} --out {output} > {log} 2>&1"
