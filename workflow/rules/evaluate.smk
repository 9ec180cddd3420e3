# Stage rules: see workflow/rules/common.smk for input functions.
