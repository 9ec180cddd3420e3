# Spectral rendering with Mitsuba 3: noisy ladder, references, aux features. The three
# color render rules are one command (render_noisy's) with their own outputs and params;
# render_aux has its own (the aux render's options).


rule render_noisy:
    output:
        exr=noisy(),
        timing=f"{TIMINGS}/render_noisy/{{scene}}/{{view}}/{{spp}}.json",
    log:
        f"{LOGS}/render_noisy/{{scene}}/{{view}}/{{spp}}.log",
    benchmark:
        f"{BENCHMARKS}/render_noisy/{{scene}}/{{view}}/{{spp}}.tsv"
    priority: trainings_first
    conda:
        "../../envs/render.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=noisy_runtime,
    params:
        role="noisy",
        spp=noisy_spp,
        # Noisy inputs keep the independent sampler: that is the noise users have.
        sampler="independent",
        camera=camera_json,
        seed=noisy_seed,
        variation=scene_variation,
        width=config["image"]["width"],
        height=config["image"]["height"],
    shell:
        "specdenoise render --role {params.role} --scene {wildcards.scene}"
        " --camera '{params.camera}' --width {params.width} --height {params.height}"
        " --spp {params.spp} --sampler {params.sampler} --seed {params.seed} {params.variation}"
        " --threads {threads} --out {output.exr} --timing {output.timing} > {log} 2>&1"


# Extra independent realizations of a training view: the same render, another seed.
use rule render_noisy as render_noisy_realization with:
    output:
        exr=noisy(realization="{k}"),
        timing=f"{TIMINGS}/render_noisy_realization/{{scene}}/{{view}}/{{spp}}_r{{k}}.json",
    log:
        f"{LOGS}/render_noisy_realization/{{scene}}/{{view}}/{{spp}}_r{{k}}.log",
    benchmark:
        f"{BENCHMARKS}/render_noisy_realization/{{scene}}/{{view}}/{{spp}}_r{{k}}.tsv"


# Each reference is the mean of two independent halves (reference_spp/2 each): their
# difference measures the reference's own noise on every view, and metrics can
# remove it (dual-reference estimates, specdenoise.metrics). With
# render.train_reference_halves 1, a trained view outside validation has reference_a
# alone (reference_halves_of).
use rule render_noisy as render_reference with:
    output:
        exr=reference(half="{half}"),
        timing=f"{TIMINGS}/render_reference/{{scene}}/{{view}}/{{half}}.json",
    log:
        f"{LOGS}/render_reference/{{scene}}/{{view}}/{{half}}.log",
    benchmark:
        f"{BENCHMARKS}/render_reference/{{scene}}/{{view}}/{{half}}.tsv"
    threads: config["render"]["reference_threads"]
    resources:
        mem_mb=2000,
        runtime=reference_runtime,
    params:
        role=reference_role,
        spp=reference_half_spp,
        sampler=reference_sampler,
        camera=camera_json,
        seed=reference_seed,
        variation=scene_variation,
        width=config["image"]["width"],
        height=config["image"]["height"],


rule reference_mean:
    input:
        a=reference(half="a"),
        b=second_reference_half,
    output:
        reference(),
    log:
        f"{LOGS}/reference_mean/{{scene}}/{{view}}.log",
    priority: trainings_first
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
        exr=aux(),
        timing=f"{TIMINGS}/render_aux/{{scene}}/{{view}}.json",
    log:
        f"{LOGS}/render_aux/{{scene}}/{{view}}.log",
    benchmark:
        f"{BENCHMARKS}/render_aux/{{scene}}/{{view}}.tsv"
    priority: trainings_first
    conda:
        "../../envs/render.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        spp=config["render"]["aux_spp"],
        features=config["render"]["aux_features"],
        camera=camera_json,
        seed=aux_seed,
        variation=scene_variation,
        width=config["image"]["width"],
        height=config["image"]["height"],
    shell:
        "specdenoise render --role aux --aux-features {params.features} --scene {wildcards.scene}"
        " --camera '{params.camera}' --width {params.width} --height {params.height}"
        " --spp {params.spp} --sampler independent --seed {params.seed} {params.variation}"
        " --threads {threads} --out {output.exr} --timing {output.timing} > {log} 2>&1"
