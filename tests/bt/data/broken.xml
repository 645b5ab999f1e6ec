<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence>
      <RetryUntilSuccessful num_attempts="three">
        <Scripted/>
      </RetryUntilSuccessful>
      <Scriptd/>
    </Sequence>
  </BehaviorTree>
</root>
