<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence><Script code="armed := false"/><Precondition if="armed" else="SUCCESS"><Script code="fired := 1"/></Precondition><Precondition if="!armed"><Script code="safe := 1"/></Precondition></Sequence>
  </BehaviorTree>
</root>
