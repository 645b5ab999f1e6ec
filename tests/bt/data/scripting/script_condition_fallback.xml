<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence><Script code="battery := 0.15"/><Fallback><ScriptCondition code="battery &gt; 0.2"/><Script code="mode := 'charge'"/></Fallback></Sequence>
  </BehaviorTree>
</root>
