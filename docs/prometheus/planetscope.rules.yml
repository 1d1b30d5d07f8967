# Example alert rules for planetscope's /metrics (docs/api.md, "GET /metrics"). Every API node serves the
# same per-asset series (they read one database), so the rules take the max over nodes by asset_id.
# Checked in CI with `promtool check rules` and `promtool test rules planetscope.rules.test.yml`.
groups:
  - name: planetscope-assets
    rules:
      # the asset's condition fused over its records (docs/api.md, "GET /v1/assets/{asset_id}/condition"): the
      # considered verdict, that one noisy record neither raises nor clears
      - alert: PlanetscopeAssetConditionAlarm
        expr: max by (asset_id) (planetscope_asset_condition_state) == 2
        for: 1m
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.asset_id }}: planet-bearing looseness alarm (its condition over its records)"
      - alert: PlanetscopeAssetConditionWatch
        expr: max by (asset_id) (planetscope_asset_condition_state) == 1
        for: 1m
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.asset_id }}: planet-bearing looseness watch (its condition over its records)"
      # the latest record's own reading, for assets without a baseline yet or to see each record
      - alert: PlanetscopeAssetAlarm
        expr: max by (asset_id) (planetscope_asset_state) == 2
        for: 1m
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.asset_id }}: planet-bearing looseness alarm"
          description: >-
            The latest diagnosis of {{ $labels.asset_id }} is alarm (degree
            {{ with printf `max(planetscope_asset_degree_percent{asset_id="%s"})` $labels.asset_id | query }}{{ . | first | value | printf "%.0f" }}{{ end }} %).
            Open /console/assets/{{ $labels.asset_id }}.
      - alert: PlanetscopeAssetWatch
        expr: max by (asset_id) (planetscope_asset_state) == 1
        for: 30m
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.asset_id }}: planet-bearing looseness watch"
      - alert: PlanetscopeAssetSilent
        # no record measured for 6 h: the turbine's CMS, its link or its SCADA integration has stopped
        expr: time() - max by (asset_id) (planetscope_asset_last_measurement_timestamp_seconds) > 6 * 3600
        for: 15m
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.asset_id }}: no record for {{ $value | humanizeDuration }}"
  - name: planetscope-service
    rules:
      - alert: PlanetscopeDiagnosisSlow
        # 95 % of diagnoses should reach their outcome within a minute of being accepted
        expr: >-
          histogram_quantile(0.95,
            sum by (le) (rate(planetscope_diagnosis_duration_seconds_bucket{phase="total"}[15m]))) > 60
        for: 15m
        labels:
          severity: warning
        annotations:
          summary: "diagnoses take {{ $value | humanizeDuration }} (95th percentile) from acceptance to outcome"
      - alert: PlanetscopeJobsBacklog
        expr: max(planetscope_jobs{status="queued"}) > 500
        for: 30m
        labels:
          severity: warning
        annotations:
          summary: "{{ $value }} jobs queued for 30 min: the workers do not keep up"
      - alert: PlanetscopeWebhookDeadLetters
        # a notification that no attempt delivered within its retry window (a day): a receiver is gone or
        # refuses; list them with GET /v1/webhooks/{id}/deliveries?status=dead and redeliver
        expr: max(planetscope_webhook_deliveries_stored{status="dead"}) > 0
        for: 5m
        labels:
          severity: warning
        annotations:
          summary: "{{ $value }} webhook deliveries are dead-lettered"
      - alert: PlanetscopeWebhookBacklog
        # notifications waiting for a receiver for more than an hour, in number: the receivers are down
        expr: max(planetscope_webhook_deliveries_stored{status="pending"}) > 100
        for: 1h
        labels:
          severity: warning
        annotations:
          summary: "{{ $value }} webhook deliveries are waiting for their receivers"
