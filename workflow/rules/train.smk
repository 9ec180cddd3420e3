# Stage rules: see workflow/rules/common.smk for input functions.
# SRd: train the U-Net on the training views and export it to ONNX (denoise.smk runs it).
# {model} is "srd" (the configured train.design) or "srd_poster" (the poster's design);
# a scene with usage glass_expert adds the glass expert to "srd".


rule train_srd:
    input:
        get_srd_training_inputs,
    output:
        SRD_MODEL_FILES,
    log:
        f"{LOGS}/train_srd/{{model}}.log",
    benchmark:
        f"{BENCHMARKS}/train_srd/{{model}}.tsv"
    priority: 1
    conda:
        "../../envs/train.yaml"
    threads: config["train"]["threads"]
    resources:
        mem_mb=4000,
        runtime=60,
    params:
        views=srd_train_view_dirs(),
        extra=srd_extra_inputs_option,
        spp=config["render"]["input_spp"],
        realizations=config["render"]["train_realizations"],
        seed=config["seed"],
        train=srd_train_config_json,
        device=config["train"]["device"],
        model_dir=srd_model_dir,
    shell:
        "specdenoise train --views {params.views} {params.extra} --spp {params.spp}"
        " --realizations {params.realizations} --config '{params.train}' --seed {params.seed}"
        " --threads {threads} --device {params.device} --out {params.model_dir} > {log} 2>&1"


# The glass expert: "srd" fine-tuned on the glass_expert scenes' views alone
# (common.smk); export_srd puts it into srd.onnx.
rule train_glass_expert:
    input:
        start=[f.format(model="srd") for f in SRD_MODEL_FILES],
        renders=get_glass_expert_renders,
    output:
        GLASS_EXPERT_FILES,
    log:
        f"{LOGS}/train_glass_expert/srd.log",
    benchmark:
        f"{BENCHMARKS}/train_glass_expert/srd.tsv"
    priority: 1
    conda:
        "../../envs/train.yaml"
    threads: config["train"]["threads"]
    resources:
        mem_mb=4000,
        runtime=30,
    params:
        views=glass_expert_view_dirs(),
        init=folder_of("start"),
        spp=config["render"]["input_spp"],
        realizations=config["render"]["train_realizations"],
        seed=config["seed"],
        train=glass_expert_config_json,
        device=config["train"]["device"],
        model_dir=srd_model_dir,
    shell:
        "specdenoise train --views {params.views} --init {params.init} --spp {params.spp}"
        " --realizations {params.realizations} --config '{params.train}' --seed {params.seed}"
        " --threads {threads} --device {params.device} --out {params.model_dir} > {log} 2>&1"


rule export_srd:
    input:
        unpack(get_export_inputs),
    output:
        SRD_ONNX,
    log:
        f"{LOGS}/export_srd/{{model}}.log",
    conda:
        "../../envs/train.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    params:
        model_dir=srd_model_dir,
        expert=export_expert_option,
        precision=export_precision,
        transfer_cap=export_transfer_cap_option,
    shell:
        "specdenoise export --model-dir {params.model_dir} {params.expert}"
        " --precision {params.precision} {params.transfer_cap} --out {output} > {log} 2>&1"
