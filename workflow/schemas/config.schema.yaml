$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  Configuration of the granflow study workflow (workflow/config/config.yaml). Unknown keys are
  refused so that a typo does not silently fall back to a default.
type: object
additionalProperties: false
definitions:
  positive_number: {type: number, exclusiveMinimum: 0}
  # `--config 'V_top=[10]'` passes list items as strings: numeric strings are accepted
  number_or_numeric_string:
    anyOf:
      - {type: number}
      - {type: string, pattern: "^[-+]?([0-9]+[.]?[0-9]*|[.][0-9]+)([eE][-+]?[0-9]+)?$"}
  resources:
    type: object
    additionalProperties: false
    properties:
      threads: {type: integer, minimum: 1}
      mem_mb: {type: integer, minimum: 1}
      runtime: {type: integer, minimum: 1, description: minutes}
    required: [threads, mem_mb, runtime]
properties:
  results:
    type: string
    minLength: 1
    description: root directory of every output, relative to the working directory
  engine:
    enum: [granflow, lammps]
    default: granflow
    description: >
      the simulate rule's engine: granflow's DEM, or LAMMPS (pip install -e '.[lammps]'),
      which runs the same protocol on the same cell under `mpirun -np threads` and writes the
      same run directory (docs/workflow.md#engines)
  lammps:
    type: object
    additionalProperties: false
    default: {}
    description: >
      `engine: lammps` on a cluster (docs/workflow.md#engines): `executable`, your own LAMMPS
      (a path or a name on PATH, e.g. a module's lmp; default: $GRANFLOW_LMP, else the lammps
      extra's wheel); `launcher`, the command that starts the ranks with {ranks} for the
      rule's threads, e.g. "srun -n {ranks}" (default: mpirun -launcher fork -np threads)
    properties:
      executable: {type: [string, "null"], minLength: 1, default: null}
      launcher: {type: [string, "null"], minLength: 1, default: null}
  V_top:
    type: array
    minItems: 1
    uniqueItems: true
    items: {$ref: "#/definitions/number_or_numeric_string"}
    description: top-wall velocities (d sqrt(P0/m))
  seeds:
    type: array
    minItems: 1
    uniqueItems: true
    items:
      anyOf:
        - {type: integer, minimum: 0}
        - {type: string, pattern: "^[0-9]+$"}
  simulate:
    type: object
    description: >
      extra `granflow simulate --set key=value` parameters for every run; the simulator checks
      names and ranges itself. V_top, seed and threads are set by the workflow.
    not:
      anyOf:
        - required: [V_top]
        - required: [seed]
        - required: [threads]
    additionalProperties: {type: [number, string, boolean, "null"]}
  relax:
    type: object
    additionalProperties: false
    description: >
      the relaxation runs of the `relaxed_states` target (docs/workflow.md#relaxed-starting-states):
      for each V_top one long run with the study's simulate settings of that V_top (without its
      init_state) and `simulate`, whose snapshots nearest `state_times` become the state file
      results/states/V{V}.parquet
    properties:
      V_top:
        type: array
        items: {$ref: "#/definitions/number_or_numeric_string"}
      seed: {type: integer, minimum: 0}
      simulate:
        type: object
        not:
          anyOf:
            - required: [V_top]
            - required: [seed]
            - required: [threads]
            - required: [init_state]
        additionalProperties: {type: [number, string, boolean, "null"]}
      state_times:
        type: array
        minItems: 1
        items: {$ref: "#/definitions/positive_number"}
    required: [V_top, seed, simulate, state_times]
  simulate_by_V_top:
    type: object
    description: >
      more `granflow simulate --set` parameters for the runs of one V_top (key: the V_top
      value), over those of `simulate`; e.g. a longer production where the pressure
      fluctuates slowly. V_top, seed and threads are set by the workflow.
    additionalProperties:
      type: object
      not:
        anyOf:
          - required: [V_top]
          - required: [seed]
          - required: [threads]
      additionalProperties: {type: [number, string, boolean, "null"]}
  average:
    type: object
    additionalProperties: false
    properties:
      windows:
        type: array
        minItems: 1
        uniqueItems: true
        items: {$ref: "#/definitions/positive_number"}
      methods:
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [babic, artoni]}
      kernel: {enum: [heaviside, lucy, gaussian]}
      extra_args: {type: string, default: ""}
    required: [windows, methods, kernel]
  analysis:
    type: object
    additionalProperties: false
    properties:
      bulk_margin: {$ref: "#/definitions/positive_number"}
      wall_zone: {$ref: "#/definitions/positive_number"}
      edge: {type: number, minimum: 0}
      reference:
        type: object
        additionalProperties: false
        properties:
          method: {enum: [babic, artoni]}
          window: {$ref: "#/definitions/positive_number"}
        required: [method, window]
      figure_window: {$ref: "#/definitions/positive_number"}
      layering_zone: {$ref: "#/definitions/positive_number"}
    required: [bulk_margin, wall_zone, edge, reference, figure_window, layering_zone]
  rheology:
    type: object
    description: >
      present: the workflow's target is the rheology study (tables/rheology.parquet,
      tables/rheology_fits.parquet, figures/rheology_*) instead of the paper's tables and figures
    additionalProperties: false
    properties:
      window: {$ref: "#/definitions/positive_number"}
      method: {enum: [babic, artoni]}
      linear_I_max: {$ref: "#/definitions/positive_number"}
      local_spacing: {$ref: "#/definitions/positive_number"}
    required: [window, method, linear_I_max, local_spacing]
  resources:
    type: object
    additionalProperties: false
    properties:
      simulate: {$ref: "#/definitions/resources"}
      average: {$ref: "#/definitions/resources"}
      layering: {$ref: "#/definitions/resources"}
      tables: {$ref: "#/definitions/resources"}
      figures: {$ref: "#/definitions/resources"}
    required: [simulate, average, layering, tables, figures]
required: [results, V_top, seeds, simulate, average, analysis, resources]
