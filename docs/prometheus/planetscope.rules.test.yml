# promtool test rules planetscope.rules.test.yml (run by tests/app/test_prometheus_rules.py)
rule_files:
  - planetscope.rules.yml
evaluation_interval: 1m
tests:
  - interval: 1m
    input_series:
      # two API nodes serve the same fleet
      - series: 'planetscope_asset_state{asset_id="WTG-01",instance="api-a"}'
        values: "0 0 2 2 2 2"
      - series: 'planetscope_asset_state{asset_id="WTG-01",instance="api-b"}'
        values: "0 0 2 2 2 2"
      - series: 'planetscope_asset_degree_percent{asset_id="WTG-01",instance="api-a"}'
        values: "5 5 57 57 57 57"
      - series: 'planetscope_asset_state{asset_id="WTG-02",instance="api-a"}'
        values: "0x40 1x40"
    alert_rule_test:
      - eval_time: 2m
        alertname: PlanetscopeAssetAlarm
        exp_alerts: []  # pending: not yet for 1 m
      - eval_time: 4m
        alertname: PlanetscopeAssetAlarm
        exp_alerts:
          - exp_labels:
              severity: critical
              asset_id: WTG-01
            exp_annotations:
              summary: "WTG-01: planet-bearing looseness alarm"
              description: "The latest diagnosis of WTG-01 is alarm (degree 57 %). Open /console/assets/WTG-01."
      - eval_time: 60m
        alertname: PlanetscopeAssetWatch
        exp_alerts: []  # watch since 41 m: not yet 30 m
      - eval_time: 75m
        alertname: PlanetscopeAssetWatch
        exp_alerts:
          - exp_labels:
              severity: warning
              asset_id: WTG-02
            exp_annotations:
              summary: "WTG-02: planet-bearing looseness watch"
  - interval: 1m
    input_series:
      # scraped every minute: WTG-03 measured at t = 0 and never again; WTG-04 posts a record a minute
      - series: 'planetscope_asset_last_measurement_timestamp_seconds{asset_id="WTG-03"}'
        values: "0x600"
      - series: 'planetscope_asset_last_measurement_timestamp_seconds{asset_id="WTG-04"}'
        values: "0+60x600"
    alert_rule_test:
      - eval_time: 5h
        alertname: PlanetscopeAssetSilent
        exp_alerts: []
      - eval_time: 7h
        alertname: PlanetscopeAssetSilent
        exp_alerts:
          - exp_labels:
              severity: warning
              asset_id: WTG-03
            exp_annotations:
              summary: "WTG-03: no record for 7h 0m 0s"
  - interval: 1m
    input_series:
      # 60 diagnoses a minute, all done within 2.5 s
      - series: 'planetscope_diagnosis_duration_seconds_bucket{phase="total",outcome="done",le="2.5"}'
        values: "0+60x60"
      - series: 'planetscope_diagnosis_duration_seconds_bucket{phase="total",outcome="done",le="60"}'
        values: "0+60x60"
      - series: 'planetscope_diagnosis_duration_seconds_bucket{phase="total",outcome="done",le="+Inf"}'
        values: "0+60x60"
    alert_rule_test:
      - eval_time: 45m
        alertname: PlanetscopeDiagnosisSlow
        exp_alerts: []
  - interval: 1m
    input_series:
      # 60 a minute, every one past 300 s
      - series: 'planetscope_diagnosis_duration_seconds_bucket{phase="total",outcome="done",le="60"}'
        values: "0x60"
      - series: 'planetscope_diagnosis_duration_seconds_bucket{phase="total",outcome="done",le="600"}'
        values: "0+60x60"
      - series: 'planetscope_diagnosis_duration_seconds_bucket{phase="total",outcome="done",le="+Inf"}'
        values: "0+60x60"
    alert_rule_test:
      - eval_time: 45m
        alertname: PlanetscopeDiagnosisSlow
        exp_alerts:
          - exp_labels:
              severity: warning
            exp_annotations:
              summary: "diagnoses take 9m 33s (95th percentile) from acceptance to outcome"
  - interval: 1m
    input_series:
      # WTG-05's condition: normal, watch from minute 10, alarm from minute 20; WTG-06 learning (no sample)
      - series: 'planetscope_asset_condition_state{asset_id="WTG-05",instance="api-a"}'
        values: "0x9 1x9 2x20"
      - series: 'planetscope_asset_condition_state{asset_id="WTG-05",instance="api-b"}'
        values: "0x9 1x9 2x20"
    alert_rule_test:
      - eval_time: 5m
        alertname: PlanetscopeAssetConditionWatch
        exp_alerts: []
      - eval_time: 15m
        alertname: PlanetscopeAssetConditionWatch
        exp_alerts:
          - exp_labels:
              severity: warning
              asset_id: WTG-05
            exp_annotations:
              summary: "WTG-05: planet-bearing looseness watch (its condition over its records)"
      - eval_time: 25m
        alertname: PlanetscopeAssetConditionWatch
        exp_alerts: []  # alarm now
      - eval_time: 25m
        alertname: PlanetscopeAssetConditionAlarm
        exp_alerts:
          - exp_labels:
              severity: critical
              asset_id: WTG-05
            exp_annotations:
              summary: "WTG-05: planet-bearing looseness alarm (its condition over its records)"
  - interval: 1m
    input_series:
      # two nodes scrape the same table: no dead letter for 30 min, then one, then two
      - series: 'planetscope_webhook_deliveries_stored{status="dead",instance="a"}'
        values: "0x30 1x10 2x30"
      - series: 'planetscope_webhook_deliveries_stored{status="dead",instance="b"}'
        values: "0x30 1x10 2x30"
      - series: 'planetscope_webhook_deliveries_stored{status="pending",instance="a"}'
        values: "5x70"
    alert_rule_test:
      - eval_time: 33m
        alertname: PlanetscopeWebhookDeadLetters
        exp_alerts: []  # pending: not yet for 5 m
      - eval_time: 50m
        alertname: PlanetscopeWebhookDeadLetters
        exp_alerts:
          - exp_labels:
              severity: warning
            exp_annotations:
              summary: "2 webhook deliveries are dead-lettered"
      - eval_time: 70m
        alertname: PlanetscopeWebhookBacklog
        exp_alerts: []
