# Train/test split by viewpoint, and the reference noise floor.


rule split:
    output:
        f"{RESULTS}/split.json",
    log:
        f"{LOGS}/split.log",
    conda:
        "../../envs/render.yaml"
    params:
        views=json.dumps(
            {
                s: len(views_of(s))
                for s in SCENES
                if scene_config(s)["usage"] == "train_test"
            }
        ),
        test_fraction=config["split"]["test_fraction"],
        seed=config["seed"],
    shell:
        "specdenoise split --views '{params.views}' --test-fraction {params.test_fraction}"
        " --seed {params.seed} --out {output} > {log} 2>&1"


rule noise_floor:
    input:
        unpack(get_noise_floor_inputs),
    output:
        f"{RESULTS}/tables/noise_floor.csv",
    log:
        f"{LOGS}/noise_floor.log",
    conda:
        "../../envs/evaluate.yaml"
    params:
        exposure=json.dumps({s: scene_config(s)["exposure"] for s in SCENES}),
    shell:
        "specdenoise noise-floor --reference {input.reference} --reference-b {input.reference_b}"
        " --noisy {input.noisy} --exposure '{params.exposure}' --out {output} > {log} 2>&1"
